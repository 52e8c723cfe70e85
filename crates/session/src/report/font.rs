//! The report's two fonts, the standard PDF fonts Helvetica and Helvetica-Bold (never embedded): text
//! encoded as WinAnsi bytes, and advance widths read from Adobe's font metrics (AFM) shipped by the
//! `pdf-core-14-font-afms` crate, so text can be measured, right-aligned and wrapped.

use std::collections::HashMap;
use std::sync::OnceLock;

/// One of the report's fonts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Font {
    Regular,
    Bold,
}

impl Font {
    pub const ALL: [Font; 2] = [Font::Regular, Font::Bold];

    /// The standard-14 base font name.
    pub fn base_font(self) -> &'static str {
        match self {
            Font::Regular => "Helvetica",
            Font::Bold => "Helvetica-Bold",
        }
    }

    /// The resource name pages use for this font.
    pub fn resource(self) -> &'static str {
        match self {
            Font::Regular => "F1",
            Font::Bold => "F2",
        }
    }

    fn afm(self) -> &'static str {
        match self {
            Font::Regular => pdf_core_14_font_afms::HELVETICA,
            Font::Bold => pdf_core_14_font_afms::HELVETICA_BOLD,
        }
    }

    /// Advance widths in 1/1000 em for WinAnsi codes 0..=255 (0 where the code has no glyph).
    pub fn widths(self) -> &'static [u16; 256] {
        static REGULAR: OnceLock<[u16; 256]> = OnceLock::new();
        static BOLD: OnceLock<[u16; 256]> = OnceLock::new();
        let cell = match self {
            Font::Regular => &REGULAR,
            Font::Bold => &BOLD,
        };
        cell.get_or_init(|| win_ansi_widths(self.afm()))
    }

    /// Width of `text` set at `size` points, in points.
    pub fn width(self, text: &str, size: f32) -> f32 {
        let w = self.widths();
        let units: u32 = encode(text)
            .iter()
            .map(|&c| u32::from(w[usize::from(c)]))
            .sum();
        units as f32 * size / 1000.0
    }
}

/// Width used for a glyph that the metrics do not list (Helvetica's average lowercase advance).
const FALLBACK_WIDTH: u16 = 556;

/// Glyph advance widths by name from an AFM file's `C code ; WX width ; N name ; ...` lines.
fn afm_widths(afm: &str) -> HashMap<&str, u16> {
    let mut out = HashMap::new();
    for line in afm.lines().filter(|l| l.starts_with("C ")) {
        let mut width = None;
        let mut name = None;
        for field in line.split(';').map(str::trim) {
            if let Some(w) = field.strip_prefix("WX ") {
                width = w.trim().parse::<u16>().ok();
            } else if let Some(n) = field.strip_prefix("N ") {
                name = Some(n.trim());
            }
        }
        if let (Some(w), Some(n)) = (width, name) {
            out.insert(n, w);
        }
    }
    out
}

fn win_ansi_widths(afm: &str) -> [u16; 256] {
    let by_name = afm_widths(afm);
    std::array::from_fn(|code| match glyph_name(code as u8) {
        Some(name) => by_name.get(name).copied().unwrap_or(FALLBACK_WIDTH),
        None => 0,
    })
}

/// Glyph names of printable ASCII (codes 32..=126) in WinAnsiEncoding.
const ASCII_NAMES: [&str; 95] = [
    "space",
    "exclam",
    "quotedbl",
    "numbersign",
    "dollar",
    "percent",
    "ampersand",
    "quotesingle",
    "parenleft",
    "parenright",
    "asterisk",
    "plus",
    "comma",
    "hyphen",
    "period",
    "slash",
    "zero",
    "one",
    "two",
    "three",
    "four",
    "five",
    "six",
    "seven",
    "eight",
    "nine",
    "colon",
    "semicolon",
    "less",
    "equal",
    "greater",
    "question",
    "at",
    "A",
    "B",
    "C",
    "D",
    "E",
    "F",
    "G",
    "H",
    "I",
    "J",
    "K",
    "L",
    "M",
    "N",
    "O",
    "P",
    "Q",
    "R",
    "S",
    "T",
    "U",
    "V",
    "W",
    "X",
    "Y",
    "Z",
    "bracketleft",
    "backslash",
    "bracketright",
    "asciicircum",
    "underscore",
    "grave",
    "a",
    "b",
    "c",
    "d",
    "e",
    "f",
    "g",
    "h",
    "i",
    "j",
    "k",
    "l",
    "m",
    "n",
    "o",
    "p",
    "q",
    "r",
    "s",
    "t",
    "u",
    "v",
    "w",
    "x",
    "y",
    "z",
    "braceleft",
    "bar",
    "braceright",
    "asciitilde",
];

/// Glyph names of codes 160..=255, where WinAnsiEncoding agrees with Latin-1.
const LATIN1_NAMES: [&str; 96] = [
    "space",
    "exclamdown",
    "cent",
    "sterling",
    "currency",
    "yen",
    "brokenbar",
    "section",
    "dieresis",
    "copyright",
    "ordfeminine",
    "guillemotleft",
    "logicalnot",
    "hyphen",
    "registered",
    "macron",
    "degree",
    "plusminus",
    "twosuperior",
    "threesuperior",
    "acute",
    "mu",
    "paragraph",
    "periodcentered",
    "cedilla",
    "onesuperior",
    "ordmasculine",
    "guillemotright",
    "onequarter",
    "onehalf",
    "threequarters",
    "questiondown",
    "Agrave",
    "Aacute",
    "Acircumflex",
    "Atilde",
    "Adieresis",
    "Aring",
    "AE",
    "Ccedilla",
    "Egrave",
    "Eacute",
    "Ecircumflex",
    "Edieresis",
    "Igrave",
    "Iacute",
    "Icircumflex",
    "Idieresis",
    "Eth",
    "Ntilde",
    "Ograve",
    "Oacute",
    "Ocircumflex",
    "Otilde",
    "Odieresis",
    "multiply",
    "Oslash",
    "Ugrave",
    "Uacute",
    "Ucircumflex",
    "Udieresis",
    "Yacute",
    "Thorn",
    "germandbls",
    "agrave",
    "aacute",
    "acircumflex",
    "atilde",
    "adieresis",
    "aring",
    "ae",
    "ccedilla",
    "egrave",
    "eacute",
    "ecircumflex",
    "edieresis",
    "igrave",
    "iacute",
    "icircumflex",
    "idieresis",
    "eth",
    "ntilde",
    "ograve",
    "oacute",
    "ocircumflex",
    "otilde",
    "odieresis",
    "divide",
    "oslash",
    "ugrave",
    "uacute",
    "ucircumflex",
    "udieresis",
    "yacute",
    "thorn",
    "ydieresis",
];

/// The characters of codes 128..=159, where WinAnsiEncoding differs from Latin-1: (char, code, name).
const WIN_ANSI_EXTRA: [(char, u8, &str); 27] = [
    ('€', 0x80, "Euro"),
    ('‚', 0x82, "quotesinglbase"),
    ('ƒ', 0x83, "florin"),
    ('„', 0x84, "quotedblbase"),
    ('…', 0x85, "ellipsis"),
    ('†', 0x86, "dagger"),
    ('‡', 0x87, "daggerdbl"),
    ('ˆ', 0x88, "circumflex"),
    ('‰', 0x89, "perthousand"),
    ('Š', 0x8A, "Scaron"),
    ('‹', 0x8B, "guilsinglleft"),
    ('Œ', 0x8C, "OE"),
    ('Ž', 0x8E, "Zcaron"),
    ('‘', 0x91, "quoteleft"),
    ('’', 0x92, "quoteright"),
    ('“', 0x93, "quotedblleft"),
    ('”', 0x94, "quotedblright"),
    ('•', 0x95, "bullet"),
    ('–', 0x96, "endash"),
    ('—', 0x97, "emdash"),
    ('˜', 0x98, "tilde"),
    ('™', 0x99, "trademark"),
    ('š', 0x9A, "scaron"),
    ('›', 0x9B, "guilsinglright"),
    ('œ', 0x9C, "oe"),
    ('ž', 0x9E, "zcaron"),
    ('Ÿ', 0x9F, "Ydieresis"),
];

/// The glyph a WinAnsi code shows, `None` for control and undefined codes.
pub fn glyph_name(code: u8) -> Option<&'static str> {
    match code {
        32..=126 => ASCII_NAMES.get(usize::from(code - 32)).copied(),
        160..=255 => LATIN1_NAMES.get(usize::from(code - 160)).copied(),
        128..=159 => WIN_ANSI_EXTRA
            .iter()
            .find(|(_, c, _)| *c == code)
            .map(|(_, _, n)| *n),
        _ => None,
    }
}

/// The WinAnsi code of one character: tabs and line breaks become spaces, and a character the
/// standard fonts cannot show becomes `?`.
pub fn encode_char(c: char) -> u8 {
    match c {
        ' '..='~' | '\u{A0}'..='\u{FF}' => c as u32 as u8,
        '\t' | '\n' | '\r' => b' ',
        // The minus sign has no WinAnsi code; the hyphen stands in for it.
        '\u{2212}' => b'-',
        _ => WIN_ANSI_EXTRA
            .iter()
            .find(|(ch, _, _)| *ch == c)
            .map_or(b'?', |(_, code, _)| *code),
    }
}

/// `text` as WinAnsi bytes for a `Tj` string.
pub fn encode(text: &str) -> Vec<u8> {
    text.chars().map(encode_char).collect()
}

/// Whether every character of `text` can be shown as itself.
pub fn fully_encodable(text: &str) -> bool {
    text.chars()
        .all(|c| c == '?' || c == '\u{2212}' || c.is_whitespace() || encode_char(c) != b'?')
}

/// Breaks `text` into lines no wider than `width` points at `size`: paragraphs at line breaks,
/// lines at spaces, and a single word wider than a line at the character that overflows.
pub fn wrap(text: &str, font: Font, size: f32, width: f32) -> Vec<String> {
    let mut lines = Vec::new();
    for paragraph in text.lines() {
        let mut line = String::new();
        for word in paragraph.split_whitespace() {
            let candidate = if line.is_empty() {
                word.to_owned()
            } else {
                format!("{line} {word}")
            };
            if font.width(&candidate, size) <= width {
                line = candidate;
                continue;
            }
            if !line.is_empty() {
                lines.push(std::mem::take(&mut line));
            }
            // The word alone: split it where it overflows.
            for c in word.chars() {
                line.push(c);
                if font.width(&line, size) > width && line.chars().count() > 1 {
                    line.pop();
                    lines.push(std::mem::take(&mut line));
                    line.push(c);
                }
            }
        }
        lines.push(line);
    }
    if lines.is_empty() {
        lines.push(String::new());
    }
    lines
}

/// `text` cut to at most `width` points, with an ellipsis when it had to be cut.
pub fn fit(text: &str, font: Font, size: f32, width: f32) -> String {
    if font.width(text, size) <= width {
        return text.to_owned();
    }
    let mut out = String::new();
    for c in text.chars() {
        out.push(c);
        if font.width(&format!("{out}…"), size) > width {
            out.pop();
            break;
        }
    }
    format!("{}…", out.trim_end())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn widths_come_from_the_helvetica_metrics() {
        // H e l l o: 722 + 556 + 222 + 222 + 556 = 2278 units.
        assert!((Font::Regular.width("Hello", 10.0) - 22.78).abs() < 1e-4);
        // Bold is wider: H 722, e 556, l 278, l 278, o 611 = 2445.
        assert!((Font::Bold.width("Hello", 10.0) - 24.45).abs() < 1e-4);
        let w = Font::Regular.widths();
        assert_eq!(w[0xB0], 400, "degree");
        assert_eq!(
            w[usize::from(b'\'')],
            191,
            "quotesingle, not Standard's quoteright"
        );
        assert_eq!(w[0x96], 556, "endash");
        assert_eq!(w[0x81], 0, "undefined code");
        assert!(w[32..127].iter().all(|&x| x > 0));
    }

    #[test]
    fn text_is_encoded_as_win_ansi() {
        assert_eq!(encode("Ab 1"), b"Ab 1");
        assert_eq!(encode("90°"), [b'9', b'0', 0xB0]);
        assert_eq!(
            encode("Müller – ok"),
            [
                b'M', 0xFC, b'l', b'l', b'e', b'r', b' ', 0x96, b' ', b'o', b'k'
            ]
        );
        assert_eq!(encode("Ж\t"), b"? ");
        assert!(fully_encodable("Zoë's note: 45° ± 3"));
        assert!(!fully_encodable("Пациент"));
    }

    #[test]
    fn wrapping_keeps_every_line_inside_the_width_and_every_word() {
        let text =
            "The patient reported mild pain at the end of the fist movement.\nSecond paragraph";
        let lines = wrap(text, Font::Regular, 10.0, 120.0);
        assert!(lines.len() >= 4, "{lines:?}");
        assert!(lines.iter().all(|l| Font::Regular.width(l, 10.0) <= 120.0));
        assert_eq!(lines.last().map(String::as_str), Some("Second paragraph"));
        let rejoined: Vec<&str> = lines.iter().flat_map(|l| l.split(' ')).collect();
        let words: Vec<&str> = text.split_whitespace().collect();
        assert_eq!(rejoined, words);
        // A word longer than the line is split, not overflowed.
        let long = wrap(&"x".repeat(100), Font::Regular, 10.0, 50.0);
        assert!(long.len() > 1 && long.iter().all(|l| Font::Regular.width(l, 10.0) <= 50.0));
        let cut = fit("a rather long label", Font::Regular, 10.0, 40.0);
        assert!(
            cut.ends_with('…') && Font::Regular.width(&cut, 10.0) <= 40.0,
            "{cut}"
        );
    }
}
