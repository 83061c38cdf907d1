//! `summary.html`: the report as one self-contained page that opens in any browser without a
//! network — the Markdown summary's tables, verdicts and trial errors as HTML, every figure
//! inlined (the SVG itself, not a link), a small stylesheet, nothing fetched.
//!
//! Raw HTML inside the Markdown (there is none in what usn writes, but names come from
//! recipes and datasets) is shown as text, never interpreted. A short inline script checks,
//! once the page has loaded, that every table and figure is laid out with a visible size and
//! writes the outcome into the page (`#usn-check`, `data-status="ok"` or `"broken"`) and, when
//! something is wrong, to the console — what the headless-browser test reads.

use pulldown_cmark::{html, Event, Options, Parser, Tag};
use std::path::Path;

const STYLE: &str = "body{font-family:system-ui,-apple-system,'Segoe UI',sans-serif;\
max-width:1100px;margin:2em auto;padding:0 1em;color:#222;line-height:1.45}\
table{border-collapse:collapse;margin:1em 0;font-size:.92em}\
th,td{border:1px solid #ccc;padding:.3em .6em;text-align:left}\
th{background:#f3f3f3}tr:nth-child(even) td{background:#fafafa}\
code{background:#f4f4f4;padding:0 .2em;border-radius:3px}\
figure{margin:1.5em 0}figure svg{max-width:100%;height:auto;border:1px solid #eee}\
figcaption{color:#666;font-size:.85em}#usn-check{color:#888;font-size:.8em}";

/// The self-check run once the page has loaded (see the module documentation).
const CHECK: &str = "window.addEventListener('load',function(){\
var t=document.querySelectorAll('table'),f=document.querySelectorAll('figure svg'),bad=[];\
function seen(e){var r=e.getBoundingClientRect();return r.width>0&&r.height>0;}\
t.forEach(function(e,i){if(!seen(e))bad.push('table '+i);});\
f.forEach(function(e,i){if(!seen(e))bad.push('figure '+i);});\
var c=document.getElementById('usn-check');\
c.setAttribute('data-tables',t.length);c.setAttribute('data-figures',f.length);\
c.setAttribute('data-status',bad.length?'broken':'ok');\
c.textContent=bad.length?'not shown: '+bad.join(', '):t.length+' tables and '+f.length+' figures shown';\
if(bad.length)console.error('usn report: not shown: '+bad.join(', '));});";

/// The page for the Markdown report `markdown` of the folder `dir` (whose `figures/*.svg` the
/// Markdown's images name), titled `title`.
pub fn page(dir: &Path, title: &str, markdown: &str) -> String {
    let parser = Parser::new_ext(markdown, Options::ENABLE_TABLES).map(|event| match event {
        // Raw HTML from names in recipes or datasets is text, never markup.
        Event::Html(text) | Event::InlineHtml(text) => Event::Text(text),
        other => other,
    });
    // Images become inline figures: the SVG file itself, so the page needs nothing else.
    let mut events = Vec::new();
    let mut in_image: Option<String> = None;
    for event in parser {
        match event {
            Event::Start(Tag::Image { dest_url, .. }) => in_image = Some(dest_url.to_string()),
            Event::End(pulldown_cmark::TagEnd::Image) => {
                if let Some(src) = in_image.take() {
                    events.push(Event::Html(figure(dir, &src).into()));
                }
            }
            _ if in_image.is_some() => {}
            other => events.push(other),
        }
    }
    let mut body = String::new();
    html::push_html(&mut body, events.into_iter());
    format!(
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n\
         <meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n\
         <title>{}</title>\n<style>{STYLE}</style>\n</head>\n<body>\n{body}\
         <p id=\"usn-check\" data-status=\"pending\"></p>\n<script>{CHECK}</script>\n\
         </body>\n</html>\n",
        escape(title)
    )
}

/// The figure for the image `src` (relative to `dir`): its SVG inline, or a note when the
/// file cannot be read (or is no SVG written by usn).
fn figure(dir: &Path, src: &str) -> String {
    let name = escape(src);
    let svg = (!src.contains("..") && src.ends_with(".svg"))
        .then(|| std::fs::read_to_string(dir.join(src)).ok())
        .flatten()
        .filter(|s| s.trim_start().starts_with("<svg"));
    match svg {
        Some(svg) => format!("<figure>{svg}<figcaption>{name}</figcaption></figure>\n"),
        None => format!("<p><em>figure {name} is missing</em></p>\n"),
    }
}

/// `text` with HTML's special characters escaped.
fn escape(text: &str) -> String {
    text.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tables_and_figures_are_inlined_and_raw_html_is_text() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::create_dir(dir.path().join("figures")).unwrap();
        std::fs::write(
            dir.path().join("figures/box_s.svg"),
            "<svg width=\"10\" height=\"10\"><rect/></svg>",
        )
        .unwrap();
        let md = "# t <b>x</b>\n\n| method | ε = 0.2 |\n|---|---|\n| BC<script>alert(1)</script> | 1.0 ± 0.5 (n=2) |\n\n\
                  ![figures/box_s.svg](figures/box_s.svg)\n\n![figures/gone.svg](figures/gone.svg)\n";
        let page = page(dir.path(), "t <b>", md);
        assert!(page.contains("<title>t &lt;b&gt;</title>"), "{page}");
        assert!(
            page.contains("<table>") && page.contains("<td>1.0 ± 0.5 (n=2)</td>"),
            "{page}"
        );
        assert!(page.contains("<figure><svg width=\"10\""), "{page}");
        assert!(
            page.contains("figure figures/gone.svg is missing"),
            "{page}"
        );
        assert!(!page.contains("<script>alert"), "raw HTML was kept: {page}");
        assert!(
            page.contains("&lt;script&gt;alert(1)&lt;/script&gt;"),
            "{page}"
        );
        assert!(!page.contains("<img"), "{page}");
    }
}
