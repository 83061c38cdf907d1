//! Text that comes from outside (a dataset's `meta.json`, a journal line, a plugin's error
//! message) made safe to print on a terminal or write into a Markdown report: control
//! characters — escape sequences, bell, carriage returns, newlines — are shown escaped
//! (`\u{1b}`, `\n`) instead of acting, so such text can neither drive the terminal nor start a
//! heading or a table row of its own in `summary.md`.

use std::borrow::Cow;

/// `text` with every control character (Unicode category Cc, and the line and paragraph
/// separators) written as its Rust escape; unchanged, without copying, when it has none.
pub fn printable(text: &str) -> Cow<'_, str> {
    let unsafe_char = |c: char| c.is_control() || c == '\u{2028}' || c == '\u{2029}';
    if !text.chars().any(unsafe_char) {
        return Cow::Borrowed(text);
    }
    let mut out = String::with_capacity(text.len() + 8);
    for c in text.chars() {
        if unsafe_char(c) {
            out.extend(c.escape_default());
        } else {
            out.push(c);
        }
    }
    Cow::Owned(out)
}

/// [`printable`], also with Markdown's code-span delimiter (`` ` ``) and table separator
/// (`|`) escaped, for a value written inside a code span or a table cell of a report.
pub fn markdown_inline(text: &str) -> String {
    printable(text).replace('`', "'").replace('|', "\\|")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn control_characters_are_shown_not_obeyed() {
        assert!(matches!(printable("CartPole-v1"), Cow::Borrowed(_)));
        assert_eq!(
            printable("a\u{1b}]0;title\u{7}b\n# heading\r"),
            "a\\u{1b}]0;title\\u{7}b\\n# heading\\r"
        );
        assert_eq!(printable("x\u{2028}y"), "x\\u{2028}y");
        assert_eq!(markdown_inline("a`b|c\n"), "a'b\\|c\\n");
        // Ordinary Unicode is kept.
        assert_eq!(printable("ε = 0.4 — ok"), "ε = 0.4 — ok");
    }
}
