//! Frame ranges and level ranges as the command line and study files write them:
//! `A..B` (A up to but not including B), `A..`, `..B`, `..` and a single `K`, checked
//! against the number that exist; and frame lists as farms write them for `render
//! --frames`: ranges with a step (`A..B:S`, every S-th frame from A), single frames
//! and comma-separated combinations (`1,5,9`, `0..10,20..30:2`), with
//! [`binary_order`] for `--order binary`. Every error is one line that names the flag
//! or key and says what is allowed.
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

/// Parses a frame list for `render --frames`: comma-separated items, each `A..B`,
/// `A..`, `..B`, `..` (optionally with `:S`, every S-th frame from the item's start)
/// or one frame `K`, in frame numbers of a shot of `total` frames numbered from
/// `first`. Returns frame indices (0 = the shot's first), ascending, each once
/// (items may overlap).
///
/// ```
/// use snowfall::frames::parse_frame_list;
/// assert_eq!(parse_frame_list("0..10:4,7", 0, 48).unwrap(), vec![0, 4, 7, 8]);
/// assert_eq!(parse_frame_list("1001,1003..1005", 1001, 48).unwrap(), vec![0, 2, 3]);
/// ```
pub fn parse_frame_list(text: &str, first: u32, total: u32) -> Result<Vec<u32>> {
    let end = first.saturating_add(total);
    let last = end.saturating_sub(1);
    let allowed = format!(
        "comma-separated items, each A..B with {first} <= A < B <= {end} (the shot has {total} frames, numbered {first} to {last}), A.., ..B, one of them with :S for every S-th frame (S >= 1), or one frame {first} <= K <= {last}; e.g. 0..10,20..30:2,45"
    );
    let shown = crate::error::clip(text);
    let err =
        |why: String| Error::input(format!("'{shown}' {why}; allowed: {allowed}")).at("--frames");
    if text.trim().is_empty() {
        return Err(err("is empty".into()));
    }
    let mut frames = Vec::new();
    for item in text.split(',') {
        let item = item.trim();
        if item.is_empty() {
            return Err(err("has an empty item".into()));
        }
        let (range_text, step) = match item.split_once(':') {
            Some((r, s)) => {
                let step = s
                    .trim()
                    .parse::<u32>()
                    .ok()
                    .filter(|&s| s >= 1)
                    .ok_or_else(|| err(format!("has the step ':{s}', not a whole number >= 1")))?;
                if !r.contains("..") {
                    return Err(err(format!("has a step on '{r}', which is not a range")));
                }
                (r, step)
            }
            None => (item, 1),
        };
        let words = RangeWords {
            flag: "--frames",
            noun: "frame range",
            allowed: allowed.clone(),
            beyond: "goes beyond the shot",
        };
        let range = parse_range_within(range_text, first..end, words).map_err(|e| {
            let item = crate::error::clip(item);
            let why = if e.message.contains(" is empty") {
                format!("has '{item}', an empty range (A..B needs A < B)")
            } else if e.message.contains("goes beyond") {
                format!("has '{item}', which goes beyond the shot")
            } else {
                format!("has '{item}', which is not a frame or a range")
            };
            err(why)
        })?;
        frames.extend(range.step_by(step as usize).map(|n| n - first));
    }
    frames.sort_unstable();
    frames.dedup();
    Ok(frames)
}

/// `frames` in binary order, for `--order binary`: the first, the last, the middle,
/// then the quarters, the eighths, and so on, so that a shot stopped part way already
/// shows its whole length. Every frame once.
///
/// ```
/// use snowfall::frames::binary_order;
/// assert_eq!(binary_order(&[0, 1, 2, 3, 4, 5, 6, 7, 8]), vec![0, 8, 4, 2, 6, 1, 3, 5, 7]);
/// ```
pub fn binary_order(frames: &[u32]) -> Vec<u32> {
    let n = frames.len();
    if n <= 2 {
        return frames.to_vec();
    }
    let mut order = vec![0, n - 1];
    let mut intervals = std::collections::VecDeque::from([(0, n - 1)]);
    while let Some((a, b)) = intervals.pop_front() {
        if b - a < 2 {
            continue;
        }
        let mid = a + (b - a) / 2;
        order.push(mid);
        intervals.push_back((a, mid));
        intervals.push_back((mid, b));
    }
    order.into_iter().map(|i| frames[i]).collect()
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
        Error::input(format!(
            "'{}' {why}; allowed: {}",
            crate::error::clip(text),
            words.allowed
        ))
        .at(words.flag)
    };
    let num = |s: &str| -> Result<u32> {
        s.trim()
            .parse::<u32>()
            .map_err(|_| err(&format!("is not a {}", words.noun)))
    };
    // Whether the range has an end of its own (`A..B`, `..B`, `K`): only then can it
    // be empty; `A..` past the end goes beyond the shot.
    let (range, has_end) = match text.split_once("..") {
        Some((a, b)) => {
            let a = if a.trim().is_empty() {
                bounds.start
            } else {
                num(a)?
            };
            let explicit = !b.trim().is_empty();
            let b = if explicit { num(b)? } else { total };
            (a..b, explicit)
        }
        None => {
            let k = num(text)?;
            if k >= total || k < bounds.start {
                return Err(err(words.beyond));
            }
            (k..k + 1, true)
        }
    };
    if range.start >= range.end && has_end {
        return Err(err("is empty"));
    }
    if range.start >= range.end || range.end > total || range.start < bounds.start {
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

    #[test]
    fn frame_lists_combine_ranges_steps_and_single_frames() {
        let list = |t: &str| parse_frame_list(t, 0, 48).unwrap();
        assert_eq!(list("2..5"), vec![2, 3, 4]);
        assert_eq!(list("7"), vec![7]);
        assert_eq!(list("1,5,9"), vec![1, 5, 9]);
        assert_eq!(list("0..10:3"), vec![0, 3, 6, 9]);
        assert_eq!(list("0..3,20..23"), vec![0, 1, 2, 20, 21, 22]);
        assert_eq!(list("9, 0..4 ,2"), vec![0, 1, 2, 3, 9]);
        assert_eq!(list("44..:2"), vec![44, 46]);
        assert_eq!(list("..:16"), vec![0, 16, 32]);
        assert_eq!(list(".."), (0..48).collect::<Vec<_>>());
        // Shot numbers from first_frame in, indices out.
        assert_eq!(
            parse_frame_list("1001..1010:4,1047", 1001, 48).unwrap(),
            vec![0, 4, 8, 46]
        );
        for bad in [
            "", "1,,2", "0..10:0", "0..10:x", "5:2", "48", "40..50", "3..3", "a", "1;2", "-1",
        ] {
            let e = parse_frame_list(bad, 0, 48).unwrap_err();
            assert_eq!(e.exit_code(), 2, "{bad}");
            let m = e.to_string();
            assert!(m.starts_with("--frames: "), "{m}");
            assert!(m.contains("allowed: comma-separated items"), "{m}");
            assert!(!m.contains('\n'), "{m}");
        }
        let e = parse_frame_list("0..10,40..50", 0, 48)
            .unwrap_err()
            .to_string();
        assert!(e.contains("'40..50', which goes beyond the shot"), "{e}");
    }

    #[test]
    fn binary_order_spreads_over_the_shot_and_keeps_every_frame() {
        assert_eq!(binary_order(&[]), Vec::<u32>::new());
        assert_eq!(binary_order(&[5]), vec![5]);
        assert_eq!(binary_order(&[5, 6]), vec![5, 6]);
        assert_eq!(binary_order(&[0, 1, 2]), vec![0, 2, 1]);
        assert_eq!(binary_order(&[0, 10, 20, 30, 40]), vec![0, 40, 20, 10, 30]);
        for n in 0..70u32 {
            let frames: Vec<u32> = (0..n).map(|k| 3 * k).collect();
            let mut order = binary_order(&frames);
            if n >= 2 {
                assert_eq!((order[0], order[1]), (0, 3 * (n - 1)));
            }
            order.sort_unstable();
            assert_eq!(order, frames);
        }
    }
}
