//! Frame ranges and level ranges as the command line and study files write them:
//! `A..B` (A up to but not including B), `A..`, `..B`, `..` and a single `K`, checked
//! against the number that exist. Every error is one line that names the flag or key
//! and says what is allowed.
//!
//! ```
//! use snowfall::frames::parse_frames;
//! assert_eq!(parse_frames("2..5", 0, 48).unwrap(), 2..5);
//! assert_eq!(parse_frames("7", 0, 48).unwrap(), 7..8);
//! assert!(parse_frames("40..60", 0, 48).is_err());
//! // A shot numbered from 1001 (`output.first_frame`): numbers in, indices out.
//! assert_eq!(parse_frames("1001..1003", 1001, 48).unwrap(), 0..2);
//! ```

use std::ops::Range;

use crate::error::{Error, Result};

/// Parses `A..B`, `A..`, `..B`, `..` or `K` against a shot of `total` frames
/// numbered from `first` (`output.first_frame`): the text speaks in frame numbers,
/// the range returned in frame indices (0 = the shot's first frame).
pub fn parse_frames(text: &str, first: u32, total: u32) -> Result<Range<u32>> {
    let end = first.saturating_add(total);
    let last = end.saturating_sub(1);
    let range = parse_range_within(
        text,
        first..end,
        RangeWords {
            flag: "--frames",
            noun: "frame range",
            allowed: format!(
                "A..B with {first} <= A < B <= {end} (the shot has {total} frames, numbered {first} to {last}), A.., ..B, or one frame {first} <= K <= {last}"
            ),
            beyond: "goes beyond the shot",
        },
    )?;
    Ok(range.start - first..range.end - first)
}

/// Parses `--levels` (`A..B`, `A..`, `..B`, `..` or `K`) against `levels` levels.
pub fn parse_levels(text: &str, levels: u32) -> Result<Range<u32>> {
    let last = levels.saturating_sub(1);
    parse_range(
        text,
        levels,
        RangeWords {
            flag: "--levels",
            noun: "level range",
            allowed: format!(
                "A..B with 0 <= A < B <= {levels} (the texture has levels 0 to {last}, 0 the finest), A.., ..B, or one level K <= {last}"
            ),
            beyond: "goes beyond the coarsest level",
        },
    )
}

/// How a range flag's errors read.
pub struct RangeWords {
    pub flag: &'static str,
    /// What the text should be ("frame range").
    pub noun: &'static str,
    /// What is allowed, for the message.
    pub allowed: String,
    /// Why a range past `total` is refused ("goes beyond the shot").
    pub beyond: &'static str,
}

/// Parses Rust range syntax (`A..B`, `A..`, `..B`, `..` or `K` for `K..K+1`) within
/// `0..total`; every error names `words.flag` and says what is allowed.
pub fn parse_range(text: &str, total: u32, words: RangeWords) -> Result<Range<u32>> {
    parse_range_within(text, 0..total, words)
}

/// [`parse_range`] within `bounds` (`..B` starts at `bounds.start`, `A..` ends at
/// `bounds.end`; anything outside is refused).
pub fn parse_range_within(text: &str, bounds: Range<u32>, words: RangeWords) -> Result<Range<u32>> {
    let total = bounds.end;
    let err = |why: &str| {
        Error::input(format!("'{text}' {why}; allowed: {}", words.allowed)).at(words.flag)
    };
    let num = |s: &str| -> Result<u32> {
        s.trim()
            .parse::<u32>()
            .map_err(|_| err(&format!("is not a {}", words.noun)))
    };
    let range = match text.split_once("..") {
        Some((a, b)) => {
            let a = if a.trim().is_empty() {
                bounds.start
            } else {
                num(a)?
            };
            let b = if b.trim().is_empty() { total } else { num(b)? };
            a..b
        }
        None => {
            let k = num(text)?;
            k..k.saturating_add(1)
        }
    };
    if range.start >= range.end {
        return Err(err("is empty"));
    }
    if range.end > total || range.start < bounds.start {
        return Err(err(words.beyond));
    }
    Ok(range)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_ranges_follow_rust_syntax() {
        assert_eq!(parse_frames("2..5", 0, 10).unwrap(), 2..5);
        assert_eq!(parse_frames("..3", 0, 10).unwrap(), 0..3);
        assert_eq!(parse_frames("7..", 0, 10).unwrap(), 7..10);
        assert_eq!(parse_frames("..", 0, 10).unwrap(), 0..10);
        assert_eq!(parse_frames("4", 0, 10).unwrap(), 4..5);
        // Numbered from 1001: numbers in, indices out.
        assert_eq!(parse_frames("1001..1004", 1001, 10).unwrap(), 0..3);
        assert_eq!(parse_frames("..1003", 1001, 10).unwrap(), 0..2);
        assert_eq!(parse_frames("1009..", 1001, 10).unwrap(), 8..10);
        assert_eq!(parse_frames("1005", 1001, 10).unwrap(), 4..5);
        for bad in ["0..3", "1000", "1011", "1005..1012"] {
            let e = parse_frames(bad, 1001, 10).unwrap_err();
            assert!(e.to_string().contains("numbered 1001 to 1010"), "{e}");
        }
        for bad in ["5..5", "6..2", "0..11", "10", "a..b", "-1..3", ""] {
            let e = parse_frames(bad, 0, 10).unwrap_err();
            assert_eq!(e.exit_code(), 2);
            assert!(e.to_string().starts_with("--frames: "), "{e}");
        }
    }
}
