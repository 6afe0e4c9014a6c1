//! Numbers and text from outside as the project's messages show them: numbers as typed when
//! they are short, in exponent form when written out in full they would run to hundreds of
//! digits; a file's text whole when it is short, cut when it is not.
//!
//! `f64`'s own `Display` never uses an exponent, so a configuration value of `1e308` came back in
//! an error message as 309 digits and `1e-300` as 301. [`Num`] shows those as `1e308` and
//! `1e-300`, and every ordinary value (`0.26`, `3`, `-0.5`, `NaN`, `inf`) as `Display` does.
//!
//! An error that quotes a line of a file quoted all of it: a map file of one 100 MB line (the
//! wrong file, or a binary one) filled the terminal with 100 MB. [`excerpt`] quotes a line's
//! first [`QUOTE_CHARS`] characters and says how long it is; [`clip_lines`] cuts each line of a
//! parser's message (TOML's quote the input's line, and mark the column under it).
//!
//! Some editors begin a UTF-8 file with a byte order mark (U+FEFF), which no one sees: a map
//! file saved so was refused for a first line of "\u{feff}type octile". [`strip_bom`] takes it
//! off as a file is read, so every file a user gives is read from its first visible character.

use std::fmt;

/// An `f64` shown for people: `Display` between 1e-4 and 1e15 in magnitude (and zero), the
/// shortest exponent form that reads back to the same number beyond that.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Num(pub f64);

/// Below this magnitude a number is shown in exponent form (`0.0001` is still written out).
const SMALLEST_PLAIN: f64 = 1e-4;

/// From this magnitude on a number is shown in exponent form (`1e15` has 16 digits).
const LARGEST_PLAIN: f64 = 1e15;

impl fmt::Display for Num {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let v = self.0;
        let a = v.abs();
        if v.is_finite() && v != 0.0 && !(SMALLEST_PLAIN..LARGEST_PLAIN).contains(&a) {
            write!(f, "{v:e}")
        } else {
            write!(f, "{v}")
        }
    }
}

/// The most characters of a line from outside that a message quotes.
pub const QUOTE_CHARS: usize = 80;

/// The longest line of a parser's message that [`clip_lines`] keeps whole, in characters: more
/// than any message of the project's own takes (a list of a section's keys runs to about 400).
pub const MESSAGE_LINE_CHARS: usize = 1000;

/// `s` as a message quotes it: whole when it has at most [`QUOTE_CHARS`] characters, else its
/// first [`QUOTE_CHARS`], an ellipsis and how many characters it has in all.
pub fn excerpt(s: &str) -> String {
    cut(s, QUOTE_CHARS)
}

/// `msg` with every line of more than [`MESSAGE_LINE_CHARS`] characters cut as [`excerpt`]
/// cuts (at that length): for messages of parsers that quote their input.
pub fn clip_lines(msg: &str) -> String {
    let mut out = String::with_capacity(msg.len().min(4096));
    for (i, line) in msg.split('\n').enumerate() {
        if i > 0 {
            out.push('\n');
        }
        out.push_str(&cut(line, MESSAGE_LINE_CHARS));
    }
    out
}

fn cut(s: &str, max: usize) -> String {
    match s.char_indices().nth(max) {
        None => s.to_string(),
        Some((end, _)) => format!("{}… ({} characters)", &s[..end], s.chars().count()),
    }
}

/// The byte order mark some editors write at the start of a UTF-8 file.
const BOM: char = '\u{feff}';

/// `text` without the byte order mark it may start with (one; a second one is text).
pub fn strip_bom(mut text: String) -> String {
    if text.starts_with(BOM) {
        text.drain(..BOM.len_utf8());
    }
    text
}

/// A file's bytes as its UTF-8 text, without the byte order mark it may start with; or why
/// they are no UTF-8 text, for a message that names the file: UTF-16 (which some editors and
/// shells write) said as such, else the first byte that is not UTF-8.
pub fn file_text(bytes: Vec<u8>) -> Result<String, String> {
    match String::from_utf8(bytes) {
        Ok(text) => Ok(strip_bom(text)),
        Err(e) => {
            let b = e.as_bytes();
            Err(
                if b.starts_with(&[0xff, 0xfe]) || b.starts_with(&[0xfe, 0xff]) {
                    "UTF-16 text (it starts with a UTF-16 byte order mark): save it as UTF-8".into()
                } else {
                    format!(
                        "not UTF-8 text (byte {} is not UTF-8)",
                        e.utf8_error().valid_up_to()
                    )
                },
            )
        }
    }
}

#[cfg(test)]
mod tests {
    use super::{clip_lines, excerpt, file_text, strip_bom, Num, MESSAGE_LINE_CHARS, QUOTE_CHARS};

    #[test]
    fn file_bytes_are_text_without_their_mark_or_say_what_they_are() {
        assert_eq!(file_text(b"\xef\xbb\xbfa b\n".to_vec()), Ok("a b\n".into()));
        assert_eq!(file_text(b"a b\n".to_vec()), Ok("a b\n".into()));
        for utf16 in ["a b".encode_utf16().collect::<Vec<_>>()] {
            let le: Vec<u8> = [0xfeff]
                .iter()
                .chain(&utf16)
                .flat_map(|u| u.to_le_bytes())
                .collect();
            let be: Vec<u8> = [0xfeff]
                .iter()
                .chain(&utf16)
                .flat_map(|u| u.to_be_bytes())
                .collect();
            for bytes in [le, be] {
                let e = file_text(bytes).unwrap_err();
                assert!(
                    e.starts_with("UTF-16 text") && e.ends_with("save it as UTF-8"),
                    "{e}"
                );
            }
        }
        let e = file_text(b"type octile\nheight \xff\n".to_vec()).unwrap_err();
        assert_eq!(e, "not UTF-8 text (byte 19 is not UTF-8)");
    }

    #[test]
    fn a_leading_byte_order_mark_is_taken_off_and_nothing_else() {
        assert_eq!(strip_bom("\u{feff}type octile\n".into()), "type octile\n");
        assert_eq!(strip_bom("\u{feff}\u{feff}x".into()), "\u{feff}x");
        assert_eq!(strip_bom("x\u{feff}".into()), "x\u{feff}");
        assert_eq!(strip_bom(String::new()), "");
        assert_eq!(strip_bom("\u{feff}".into()), "");
    }

    #[test]
    fn short_text_is_quoted_whole_and_long_text_cut_with_its_length() {
        assert_eq!(excerpt(""), "");
        assert_eq!(excerpt("type octile"), "type octile");
        let full = "x".repeat(QUOTE_CHARS);
        assert_eq!(excerpt(&full), full);
        let long = "x".repeat(200_000);
        assert_eq!(
            excerpt(&long),
            format!("{}… (200000 characters)", "x".repeat(QUOTE_CHARS))
        );
        // Cut between characters, never inside one; the length counts characters.
        let wide = "é".repeat(QUOTE_CHARS + 1);
        assert_eq!(
            excerpt(&wide),
            format!(
                "{}… ({} characters)",
                "é".repeat(QUOTE_CHARS),
                QUOTE_CHARS + 1
            )
        );
    }

    #[test]
    fn a_message_keeps_its_lines_and_each_long_one_is_cut() {
        let line = "y".repeat(MESSAGE_LINE_CHARS + 5);
        let msg = format!("parse error at line 1, column 3\n  |\n1 | {line}\n  |   ^\nbad key");
        let clipped = clip_lines(&msg);
        let lines: Vec<&str> = clipped.split('\n').collect();
        assert_eq!(lines.len(), 5);
        assert_eq!(lines[0], "parse error at line 1, column 3");
        assert_eq!(
            lines[2],
            format!(
                "1 | {}… ({} characters)",
                "y".repeat(MESSAGE_LINE_CHARS - 4),
                MESSAGE_LINE_CHARS + 9
            )
        );
        assert_eq!(lines[3..], ["  |   ^", "bad key"]);
        assert_eq!(clip_lines("short\n"), "short\n");
    }

    #[test]
    fn ordinary_values_read_as_display_writes_them() {
        for (v, shown) in [
            (0.26, "0.26"),
            (3.0, "3"),
            (-0.5, "-0.5"),
            (0.0, "0"),
            (-0.0, "-0"),
            (0.0001, "0.0001"),
            (123456.75, "123456.75"),
            (999999999999999.0, "999999999999999"),
            (f64::NAN, "NaN"),
            (f64::INFINITY, "inf"),
            (f64::NEG_INFINITY, "-inf"),
        ] {
            assert_eq!(Num(v).to_string(), shown, "{v:?}");
        }
    }

    #[test]
    fn huge_and_tiny_values_read_in_exponent_form_and_read_back_exactly() {
        for (v, shown) in [
            (1e308, "1e308"),
            (-1e300, "-1e300"),
            (1e15, "1e15"),
            (2.5e20, "2.5e20"),
            (1e-300, "1e-300"),
            (-3.25e-5, "-3.25e-5"),
            (f64::MAX, "1.7976931348623157e308"),
            (f64::MIN_POSITIVE, "2.2250738585072014e-308"),
            (5e-324, "5e-324"),
        ] {
            let text = Num(v).to_string();
            assert_eq!(text, shown, "{v:?}");
            assert_eq!(
                text.parse::<f64>().unwrap().to_bits(),
                v.to_bits(),
                "{text}"
            );
        }
    }
}
