//! Text that comes from a plugin (its `usn_last_error` message, names from its module) is made
//! safe before it reaches an error message, a terminal or `trials.jsonl`: at most
//! [`MAX_MESSAGE_BYTES`] bytes (the rest is counted, `… (N bytes cut)`), invalid UTF-8
//! replaced by `�`, and no terminal escape sequence, control character or bidirectional
//! override left (line breaks and tabs become spaces).

/// The most bytes of plugin-supplied text kept in one message.
pub const MAX_MESSAGE_BYTES: usize = 1024;

/// The most raw bytes read to fill one message: escape sequences and control characters are
/// dropped, so more than [`MAX_MESSAGE_BYTES`] may be needed, but never more than this.
pub(crate) const MAX_RAW_BYTES: usize = 4 * MAX_MESSAGE_BYTES;

/// `bytes` made safe to print (see the module documentation).
pub fn sanitize(bytes: &[u8]) -> String {
    let n = bytes.len().min(MAX_RAW_BYTES);
    sanitize_prefix(&bytes[..n], bytes.len())
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum State {
    Normal,
    /// After ESC.
    Escape,
    /// A control sequence (`ESC [` or U+009B) up to its final byte.
    Csi,
    /// A string (OSC, DCS, SOS, PM, APC) up to BEL or the string terminator.
    Str,
    /// ESC inside a string: `ESC \` ends it.
    StrEscape,
}

/// Like [`sanitize`] for the first bytes `prefix` of a text of `total` bytes (the rest was not
/// read); the note counts every byte not represented in the result.
pub(crate) fn sanitize_prefix(prefix: &[u8], total: usize) -> String {
    let prefix = if prefix.len() < total {
        trim_incomplete_tail(prefix)
    } else {
        prefix
    };
    let mut out = String::new();
    let mut consumed = 0usize;
    let mut state = State::Normal;
    'chunks: for chunk in prefix.utf8_chunks() {
        let invalid = (!chunk.invalid().is_empty()).then_some(('\u{fffd}', chunk.invalid().len()));
        for (c, raw) in chunk
            .valid()
            .chars()
            .map(|c| (c, c.len_utf8()))
            .chain(invalid)
        {
            let keep = match state {
                State::Normal => match c {
                    '\u{1b}' => {
                        state = State::Escape;
                        None
                    }
                    '\u{9b}' => {
                        state = State::Csi;
                        None
                    }
                    '\u{90}' | '\u{98}' | '\u{9d}' | '\u{9e}' | '\u{9f}' => {
                        state = State::Str;
                        None
                    }
                    '\n' | '\t' => Some(' '),
                    c if c.is_control() || is_bidi_control(c) => None,
                    c => Some(c),
                },
                State::Escape => {
                    state = match c {
                        '[' => State::Csi,
                        ']' | 'P' | 'X' | '^' | '_' => State::Str,
                        _ => State::Normal,
                    };
                    None
                }
                State::Csi => {
                    if !('\u{20}'..='\u{3f}').contains(&c) {
                        state = State::Normal;
                    }
                    None
                }
                State::Str => {
                    match c {
                        '\u{7}' | '\u{9c}' => state = State::Normal,
                        '\u{1b}' => state = State::StrEscape,
                        _ => {}
                    }
                    None
                }
                State::StrEscape => {
                    state = if c == '\\' { State::Normal } else { State::Str };
                    None
                }
            };
            if let Some(k) = keep {
                if out.len() + k.len_utf8() > MAX_MESSAGE_BYTES {
                    break 'chunks;
                }
                out.push(k);
            }
            consumed += raw;
        }
    }
    let cut = total - consumed;
    if cut > 0 {
        out.push_str(&format!("… ({cut} bytes cut)"));
    }
    out
}

/// Unicode's bidirectional formatting characters, which can make printed text read
/// differently from what it is.
fn is_bidi_control(c: char) -> bool {
    matches!(c, '\u{61c}' | '\u{200e}' | '\u{200f}' | '\u{202a}'..='\u{202e}' | '\u{2066}'..='\u{2069}')
}

/// `b` without a UTF-8 sequence cut short at its end (the text goes on past `b`).
fn trim_incomplete_tail(b: &[u8]) -> &[u8] {
    for back in 1..=b.len().min(3) {
        let byte = b[b.len() - back];
        if byte & 0xc0 != 0x80 {
            let need = match byte {
                0xc0..=0xdf => 2,
                0xe0..=0xef => 3,
                0xf0..=0xf7 => 4,
                _ => 1,
            };
            return if need > back { &b[..b.len() - back] } else { b };
        }
    }
    b
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plain_text_is_unchanged() {
        assert_eq!(sanitize(b"width must be > 0"), "width must be > 0");
        assert_eq!(sanitize("ε ≤ ½ — ok".as_bytes()), "ε ≤ ½ — ok");
        assert_eq!(sanitize(b""), "");
    }

    #[test]
    fn escapes_and_controls_are_removed() {
        assert_eq!(
            sanitize(b"\x1b[31;1mred\x1b[0m \x07bell\r\x1b]0;title\x07 \x1b]8;;http://x\x1b\\link\x1b]8;;\x1b\\ \x1bcreset\x00nul\x7fdel"),
            "red bell link resetnuldel"
        );
        assert_eq!(sanitize("a\u{9b}31mb\u{202e}c\u{2066}d".as_bytes()), "abcd");
        assert_eq!(sanitize(b"line 1\nline 2\tx"), "line 1 line 2 x");
        for c in sanitize(&(0u8..=255).collect::<Vec<_>>()).chars() {
            assert!(!c.is_control(), "{c:?}");
        }
    }

    #[test]
    fn invalid_utf8_is_replaced() {
        assert_eq!(sanitize(b"ok \xff\xfe end"), "ok \u{fffd}\u{fffd} end");
    }

    #[test]
    fn long_text_is_cut_and_the_rest_counted() {
        let s = sanitize(&vec![b'a'; 16 << 20]);
        assert_eq!(
            s,
            format!(
                "{}… ({} bytes cut)",
                "a".repeat(MAX_MESSAGE_BYTES),
                (16 << 20) - MAX_MESSAGE_BYTES
            )
        );
        // A cut never splits a character, and the count covers every byte not shown.
        let text = "é".repeat(MAX_MESSAGE_BYTES);
        let s = sanitize(text.as_bytes());
        assert!(s.starts_with(&"é".repeat(MAX_MESSAGE_BYTES / 2)));
        assert!(
            s.ends_with(&format!("… ({} bytes cut)", MAX_MESSAGE_BYTES)),
            "{s}"
        );
        // Reading stops after MAX_RAW_BYTES even if they were all dropped.
        let s = sanitize(&vec![0u8; 1 << 20]);
        assert_eq!(s, format!("… ({} bytes cut)", (1 << 20) - MAX_RAW_BYTES));
        // A character cut by the read limit is not shown as `�`.
        let mut b = vec![0u8; MAX_RAW_BYTES - 1];
        b.extend("é".as_bytes());
        assert_eq!(sanitize(&b), "… (2 bytes cut)");
    }
}
