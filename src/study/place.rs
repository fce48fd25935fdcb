//! Where the plots put a point's label: beside its marker, covering no marker, no label
//! already placed, and not leaving the plot area. Pure geometry in pixels, so it is
//! tested on its own ([`place`]); the plots ([`super::chart`]) measure the text and draw.

/// An axis-aligned box in pixels, `[x0, x1] x [y0, y1]`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Rect {
    pub x0: f64,
    pub y0: f64,
    pub x1: f64,
    pub y1: f64,
}

impl Rect {
    /// The box of half-size `r` centred on (`x`, `y`).
    pub fn around(x: f64, y: f64, r: f64) -> Rect {
        Rect {
            x0: x - r,
            y0: y - r,
            x1: x + r,
            y1: y + r,
        }
    }

    /// Whether the two boxes share interior (touching edges do not count).
    pub fn overlaps(&self, o: &Rect) -> bool {
        self.x0 < o.x1 && o.x0 < self.x1 && self.y0 < o.y1 && o.y0 < self.y1
    }

    /// Whether `o` lies wholly inside this box.
    pub fn contains(&self, o: &Rect) -> bool {
        o.x0 >= self.x0 && o.x1 <= self.x1 && o.y0 >= self.y0 && o.y1 <= self.y1
    }

    /// The box grown by `m` on every side.
    pub fn grown(&self, m: f64) -> Rect {
        Rect {
            x0: self.x0 - m,
            y0: self.y0 - m,
            x1: self.x1 + m,
            y1: self.y1 + m,
        }
    }

    /// Whether the point (`x`, `y`) lies inside the box (edges excluded).
    pub fn holds(&self, x: f64, y: f64) -> bool {
        x > self.x0 && x < self.x1 && y > self.y0 && y < self.y1
    }

    fn finite(&self) -> bool {
        [self.x0, self.y0, self.x1, self.y1]
            .iter()
            .all(|v| v.is_finite())
            && self.x0 <= self.x1
            && self.y0 <= self.y1
    }
}

/// One label to place: the marker it belongs to (centre and half-size, pixels) and
/// the size of its text box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Wanted {
    pub x: f64,
    pub y: f64,
    pub radius: f64,
    pub width: f64,
    pub height: f64,
}

/// Gaps tried between a marker's edge and its label, nearest first (pixels).
const RINGS: [f64; 4] = [3.0, 12.0, 24.0, 40.0];
/// Space kept free around every placed label and marker (pixels).
const PAD: f64 = 1.0;

/// The candidate boxes for `w` at `gap` from its marker, in order of preference:
/// right, left, above, below, then the four corners.
fn candidates(w: &Wanted, gap: f64) -> [Rect; 8] {
    let (x, y, r) = (w.x, w.y, w.radius);
    let (bw, bh) = (w.width, w.height);
    let d = r + gap;
    let at = |x0: f64, y0: f64| Rect {
        x0,
        y0,
        x1: x0 + bw,
        y1: y0 + bh,
    };
    [
        at(x + d, y - bh / 2.0),
        at(x - d - bw, y - bh / 2.0),
        at(x - bw / 2.0, y - d - bh),
        at(x - bw / 2.0, y + d),
        at(x + d, y - d - bh),
        at(x + d, y + d),
        at(x - d - bw, y - d - bh),
        at(x - d - bw, y + d),
    ]
}

/// The leader line of a label placed at `b` for `w`: from the marker's edge to the
/// nearest point of the box, when the box is far enough from the marker to need one.
pub fn leader(w: &Wanted, b: &Rect) -> Option<((f64, f64), (f64, f64))> {
    let (nx, ny) = (w.x.clamp(b.x0, b.x1), w.y.clamp(b.y0, b.y1));
    let (dx, dy) = (nx - w.x, ny - w.y);
    let d = dx.hypot(dy);
    (d > w.radius + LEADER_AFTER && d.is_finite())
        .then(|| ((w.x + dx / d * w.radius, w.y + dy / d * w.radius), (nx, ny)))
}

/// A label farther than this from its marker's edge gets a leader line (pixels).
const LEADER_AFTER: f64 = 8.0;

/// Whether the segment `a`-`b` passes through `r` (sampled every pixel).
fn crosses(((ax, ay), (bx, by)): ((f64, f64), (f64, f64)), r: &Rect) -> bool {
    let n = (bx - ax)
        .abs()
        .max((by - ay).abs())
        .ceil()
        .clamp(1.0, 4096.0) as usize;
    (0..=n).any(|i| {
        let t = i as f64 / n as f64;
        r.holds(ax + t * (bx - ax), ay + t * (by - ay))
    })
}

/// Places `wanted` in order (earlier labels win): each takes the first candidate box
/// (rings of growing gap, eight positions each) that lies inside `area` and overlaps
/// no box of `markers` and no label placed before it (each kept [`PAD`] apart). A
/// label that needs a [`leader`] line also needs the line to cross no other marker and
/// no placed label. A label with no such box, or with a size or position that is not
/// finite, gets `None`:
/// the caller identifies that point some other way.
pub fn place(area: Rect, markers: &[Rect], wanted: &[Wanted]) -> Vec<Option<Rect>> {
    let mut placed: Vec<Rect> = Vec::new();
    let mut out = Vec::with_capacity(wanted.len());
    for w in wanted {
        let ok = [w.x, w.y, w.radius, w.width, w.height]
            .iter()
            .all(|v| v.is_finite())
            && w.width >= 0.0
            && w.height >= 0.0;
        let found = ok
            .then(|| {
                RINGS.iter().find_map(|&gap| {
                    candidates(w, gap).into_iter().find(|c| {
                        c.finite()
                            && area.contains(c)
                            && !markers.iter().any(|m| m.grown(PAD).overlaps(c))
                            && !placed.iter().any(|p| p.grown(PAD).overlaps(c))
                            && leader(w, c).is_none_or(|line| {
                                let own = |m: &Rect| m.holds(w.x, w.y);
                                !markers.iter().any(|m| !own(m) && crosses(line, m))
                                    && !placed.iter().any(|p| crosses(line, p))
                            })
                    })
                })
            })
            .flatten();
        if let Some(r) = found {
            placed.push(r);
        }
        out.push(found);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn area() -> Rect {
        Rect {
            x0: 0.0,
            y0: 0.0,
            x1: 400.0,
            y1: 300.0,
        }
    }

    /// Every placed box inside the area, clear of every marker and of every other box.
    fn assert_clear(area: Rect, markers: &[Rect], placed: &[Option<Rect>]) {
        let boxes: Vec<Rect> = placed.iter().flatten().copied().collect();
        for (i, b) in boxes.iter().enumerate() {
            assert!(area.contains(b), "{b:?} leaves the area");
            for m in markers {
                assert!(!m.overlaps(b), "{b:?} covers marker {m:?}");
            }
            for o in &boxes[i + 1..] {
                assert!(!o.overlaps(b), "{b:?} overlaps {o:?}");
            }
        }
    }

    #[test]
    fn a_lone_label_sits_right_of_its_marker() {
        let w = Wanted {
            x: 100.0,
            y: 100.0,
            radius: 5.0,
            width: 40.0,
            height: 12.0,
        };
        let m = [Rect::around(100.0, 100.0, 5.0)];
        let p = place(area(), &m, &[w]);
        let b = p[0].unwrap();
        assert_eq!(b.x0, 108.0);
        assert_eq!((b.y0 + b.y1) / 2.0, 100.0);
    }

    #[test]
    fn labels_move_away_from_the_area_edge_and_from_each_other() {
        // At the right edge: the label goes left.
        let w = Wanted {
            x: 395.0,
            y: 150.0,
            radius: 4.0,
            width: 50.0,
            height: 12.0,
        };
        let b = place(area(), &[Rect::around(395.0, 150.0, 4.0)], &[w])[0].unwrap();
        assert!(b.x1 < 395.0);
        // Two markers side by side with the same wide label: both placed, apart.
        let ws = [
            Wanted {
                x: 200.0,
                y: 150.0,
                radius: 4.0,
                width: 60.0,
                height: 12.0,
            },
            Wanted {
                x: 212.0,
                y: 150.0,
                radius: 4.0,
                width: 60.0,
                height: 12.0,
            },
        ];
        let ms: Vec<Rect> = ws
            .iter()
            .map(|w| Rect::around(w.x, w.y, w.radius))
            .collect();
        let p = place(area(), &ms, &ws);
        assert!(p.iter().all(|b| b.is_some()));
        assert_clear(area(), &ms, &p);
    }

    #[test]
    fn a_label_with_no_room_is_not_placed() {
        // A label wider than the area.
        let w = Wanted {
            x: 200.0,
            y: 150.0,
            radius: 4.0,
            width: 500.0,
            height: 12.0,
        };
        assert_eq!(place(area(), &[], &[w]), vec![None]);
        // NaN and infinite inputs are refused, not placed somewhere odd.
        for bad in [f64::NAN, f64::INFINITY] {
            let w = Wanted {
                x: bad,
                y: 10.0,
                radius: 4.0,
                width: 20.0,
                height: 10.0,
            };
            assert_eq!(place(area(), &[], &[w]), vec![None]);
        }
        assert!(place(area(), &[], &[]).is_empty());
    }

    /// A dense cloud of markers, every one wanting a label: whatever is placed overlaps
    /// nothing, and some labels are placed.
    #[test]
    fn placed_labels_never_overlap_markers_or_each_other() {
        // A fixed pseudo-random cloud (a linear congruential sequence).
        let mut s: u64 = 0x2545_f491_4f6c_dd1d;
        let mut next = || {
            s = s
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        for round in 0..20 {
            let n = 5 + round * 6;
            let ws: Vec<Wanted> = (0..n)
                .map(|_| Wanted {
                    x: 10.0 + 380.0 * next(),
                    y: 10.0 + 280.0 * next(),
                    radius: 3.0 + 3.0 * next(),
                    width: 10.0 + 90.0 * next(),
                    height: 10.0 + 6.0 * next(),
                })
                .collect();
            let ms: Vec<Rect> = ws
                .iter()
                .map(|w| Rect::around(w.x, w.y, w.radius))
                .collect();
            let p = place(area(), &ms, &ws);
            assert_eq!(p.len(), ws.len());
            assert!(p.iter().any(|b| b.is_some()), "round {round}");
            assert_clear(area(), &ms, &p);
        }
    }
}
