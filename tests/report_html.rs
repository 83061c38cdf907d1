//! `summary.html` in a real browser: headless Chromium loads the page a run wrote (from the
//! file, with no network), runs its self-check (every table and figure laid out with a
//! visible size), and prints the DOM; the test reads the check's outcome, the counts against
//! the Markdown report's, and the browser's log for console errors. A screenshot of the page is
//! written to `target/report-html/summary.png` (the README's picture comes from it).
//!
//! Skipped, with one line saying how to enable it, where no Chromium is installed
//! (`apt-get install chromium`; `.ci/run` installs it).

mod common;

use common::{small_recipe, write_recipe};
use std::path::{Path, PathBuf};
use std::process::Command;
use usn_experiment::recipe::Recipe;
use usn_experiment::runner::{self, RunOptions};

/// The first headless-capable browser on `PATH`.
fn browser() -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    [
        "chromium",
        "chromium-browser",
        "google-chrome",
        "google-chrome-stable",
    ]
    .iter()
    .flat_map(|name| std::env::split_paths(&path).map(move |d| d.join(name)))
    .find(|p| p.is_file())
}

/// Run the browser headless on `page` with `args`: (stdout, stderr).
fn headless(browser: &Path, page: &Path, args: &[&str]) -> (String, String) {
    let profile = tempfile::tempdir().unwrap();
    let out = Command::new("timeout")
        .arg("120")
        .arg(browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--no-first-run",
            "--disable-extensions",
            "--enable-logging=stderr",
            "--v=0",
            "--virtual-time-budget=10000",
        ])
        .arg(format!("--user-data-dir={}", profile.path().display()))
        .args(args)
        .arg(format!("file://{}", page.display()))
        .output()
        .unwrap();
    (
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// The value of `attribute` on the element with id `usn-check` in `dom`.
fn check_attribute<'a>(dom: &'a str, attribute: &str) -> Option<&'a str> {
    let at = dom.find("id=\"usn-check\"")?;
    let tag_start = dom[..at].rfind('<')?;
    let tag = &dom[tag_start..tag_start + dom[tag_start..].find('>')?];
    let key = format!("{attribute}=\"");
    let from = tag.find(&key)? + key.len();
    Some(&tag[from..from + tag[from..].find('"')?])
}

#[test]
fn summary_html_shows_every_table_and_figure_in_a_browser() {
    let dir = tempfile::tempdir().unwrap();
    let recipe = Recipe::load(
        &write_recipe(dir.path(), &small_recipe(dir.path(), "")),
        &usn::registry(),
    )
    .unwrap();
    let report = runner::run(
        &recipe,
        &RunOptions {
            threads: Some(2),
            ..RunOptions::default()
        },
    )
    .unwrap();
    let page = std::path::absolute(dir.path().join("out/summary.html")).unwrap();
    let html = std::fs::read_to_string(&page).unwrap();
    // Self-contained: every figure inline, nothing fetched.
    let tables = report
        .summary
        .lines()
        .filter(|l| l.starts_with("|---"))
        .count();
    let figures = report.summary.matches("![").count();
    assert!(tables >= 4 && figures >= 4, "{}", report.summary);
    assert_eq!(html.matches("<table>").count(), tables);
    assert_eq!(html.matches("<figure><svg").count(), figures);
    assert!(
        !html.contains("src=\"http") && !html.contains("<img"),
        "it links out"
    );

    let Some(browser) = browser() else {
        eprintln!(
            "SKIPPED summary_html_shows_every_table_and_figure_in_a_browser: no Chromium on \
             PATH; enable it with: apt-get install chromium"
        );
        return;
    };
    let (dom, log) = headless(&browser, &page, &["--dump-dom"]);
    assert_eq!(
        check_attribute(&dom, "data-status"),
        Some("ok"),
        "the page's check failed:\n{log}"
    );
    assert_eq!(
        check_attribute(&dom, "data-tables"),
        Some(tables.to_string().as_str())
    );
    assert_eq!(
        check_attribute(&dom, "data-figures"),
        Some(figures.to_string().as_str())
    );
    for bad in ["Uncaught", "usn report: not shown", "CONSOLE(1)] \"Error"] {
        assert!(!log.contains(bad), "console error `{bad}`:\n{log}");
    }
    // The picture for the README.
    let shots = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/report-html");
    std::fs::create_dir_all(&shots).unwrap();
    let shot = shots.join("summary.png");
    std::fs::remove_file(&shot).ok();
    let (_, log) = headless(
        &browser,
        &page,
        &[
            &format!("--screenshot={}", shot.display()),
            "--window-size=1200,1800",
            "--hide-scrollbars",
        ],
    );
    let bytes = std::fs::read(&shot).unwrap_or_else(|e| panic!("no screenshot ({e}):\n{log}"));
    assert!(
        bytes.starts_with(b"\x89PNG") && bytes.len() > 20_000,
        "{} bytes",
        bytes.len()
    );
}
