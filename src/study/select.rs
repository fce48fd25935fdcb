//! `snowfall select`: one sweep run as a study on every (scene, frames) pair of a
//! selection file, the settings chosen on the train studies and scored on the test
//! studies. Writes `selection.csv` and `report.md` beside the studies' own folders.
//!
//! A setting's score on a set of studies is, with `baseline_spp`, the geometric mean
//! over them of its error divided by the error of the study's geometry point at
//! that spp (below 1 beats it), so that a scene with brighter or larger flakes does
//! not outweigh the others; without it, the plain mean of the errors.

use std::fmt::Write;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use super::report::{error_of, g, table_head};
use super::{PointResult, StudyOptions};
use crate::config::select::{Role, SelectDesc};
use crate::config::study::{ErrorMeasure, Point, StudyDesc, AXES};
use crate::config::{method_name, Method, Renderer};
use crate::error::{Error, Result};
use crate::film::write_atomically;

/// One study's results, as the selection reads them.
#[derive(Debug, Clone)]
pub struct StudyResults {
    /// The study's name (`<scene>-<role>`).
    pub name: String,
    pub role: Role,
    pub results: Vec<PointResult>,
    /// Per method: the label of the point that renders the study's own scene (every
    /// swept axis at the scene's value), if the sweep has it.
    pub shipped: Vec<(Method, Option<String>)>,
    /// The method the study's own scene draws with.
    pub scene_method: Option<Method>,
}

/// A setting's score on the train or the test studies.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Score {
    /// The error score (see the module docs); NaN where a study lacks the error.
    pub error: f64,
    /// The frame time as a share of the baseline's (geometric mean), or NaN.
    pub time: f64,
}

/// What was chosen for one error and one method (or any method).
#[derive(Debug, Clone, PartialEq)]
pub struct Chosen {
    pub error: ErrorMeasure,
    /// `None`: chosen among every method.
    pub method: Option<Method>,
    /// Settings that could be chosen (finite scores, within the time limit).
    pub candidates: usize,
    pub label: String,
    pub train: Score,
    pub test: Score,
    /// 1 = the best on test among the candidates.
    pub test_rank: usize,
    pub best_test_label: String,
    pub best_test: Score,
    /// The scene as shipped (each study's own point for the method).
    pub shipped_train: Score,
    pub shipped_test: Score,
}

/// Everything a selection produced.
pub struct SelectOutcome {
    pub out_dir: PathBuf,
    pub studies: Vec<StudyResults>,
    pub chosen: Vec<Chosen>,
    /// Points measured now and kept from earlier runs, over every study.
    pub measured: usize,
    pub kept: usize,
    pub phases: Vec<(String, Duration)>,
}

/// The folder a selection writes to when `--out` is not given.
pub fn default_out(desc: &SelectDesc) -> PathBuf {
    PathBuf::from("out").join(&desc.name)
}

/// The label of the point of `study` that draws its own scene with `method`.
fn shipped_label(study: &StudyDesc, method: Method) -> Result<Option<String>> {
    let axis = study.sweep.iter().position(|(a, _)| a.name == "method");
    let settings = match axis {
        Some(ai) => {
            let values = &study.sweep[ai].1;
            let name = method_name(method);
            match values.iter().position(|v| v.as_str() == Some(name)) {
                Some(v) => vec![(ai, v)],
                None => return Ok(None),
            }
        }
        None => Vec::new(),
    };
    let probe = Point {
        settings,
        geometry_spp: None,
    };
    let desc = study.point_desc(&probe)?;
    if desc.texture.methods.first() != Some(&method) {
        return Ok(None);
    }
    let own = super::report::axis_values(study, &probe, &desc);
    let columns: Vec<&str> = AXES
        .iter()
        .filter(|a| a.name != "method")
        .map(|a| a.name)
        .collect();
    let swept: Vec<usize> = study
        .sweep
        .iter()
        .filter(|(a, v)| a.name != "method" && v.len() > 1)
        .filter_map(|(a, _)| columns.iter().position(|c| *c == a.name))
        .collect();
    // The point whose swept values are the scene's own: its label, from the plan.
    for p in study.points() {
        if p.geometry_spp.is_some() {
            continue;
        }
        let d = study.point_desc(&p)?;
        if d.texture.methods.first() != Some(&method) {
            continue;
        }
        let values = super::report::axis_values(study, &p, &d);
        if swept.iter().all(|&c| values[c] == own[c]) {
            return Ok(Some(study.label(&p)));
        }
    }
    Ok(None)
}

/// Runs every study of `desc` (resuming what earlier runs finished), then chooses.
/// `opts.out_dir` receives the selection; study `S` writes to `<out_dir>/S/`.
pub fn run(desc: &SelectDesc, opts: &StudyOptions) -> Result<SelectOutcome> {
    let mut phases = Vec::new();
    let mut studies = Vec::new();
    let (mut measured, mut kept) = (0, 0);
    let n = desc.studies.len();
    for (i, s) in desc.studies.iter().enumerate() {
        let name = s.study.name.clone();
        if opts.progress {
            eprintln!(
                "select: study {}/{n}: {name} ({}, frames {}..{})",
                i + 1,
                s.role.name(),
                s.study.frames.start,
                s.study.frames.end
            );
        }
        let start = Instant::now();
        let outcome = super::run(
            &s.study,
            &StudyOptions {
                out_dir: opts.out_dir.join(&name),
                progress: opts.progress,
                fresh: opts.fresh,
                farm: None,
            },
        )?;
        measured += outcome.measured;
        kept += outcome.results.len() - outcome.measured;
        let methods = methods_of(&outcome.results);
        let shipped = methods
            .iter()
            .map(|&m| Ok((m, shipped_label(&s.study, m)?)))
            .collect::<Result<_>>()?;
        let own = Point {
            settings: Vec::new(),
            geometry_spp: None,
        };
        let scene_method = s.study.point_desc(&own)?.texture.methods.first().copied();
        studies.push(StudyResults {
            name: name.clone(),
            role: s.role,
            results: outcome.results,
            shipped,
            scene_method,
        });
        phases.push((name, start.elapsed()));
    }
    let chosen = choose(desc, &studies)?;
    let start = Instant::now();
    write(desc, opts, &studies, &chosen)?;
    phases.push(("report".into(), start.elapsed()));
    Ok(SelectOutcome {
        out_dir: opts.out_dir.clone(),
        studies,
        chosen,
        measured,
        kept,
        phases,
    })
}

/// The texture methods among `results`, in the order of [`crate::config::METHODS`].
fn methods_of(results: &[PointResult]) -> Vec<Method> {
    crate::config::METHODS
        .iter()
        .map(|(_, m)| *m)
        .filter(|m| {
            results
                .iter()
                .any(|r| r.renderer == Renderer::Volume && r.method == *m)
        })
        .collect()
}

/// `(error ratio or error, time ratio)` of `r` in one study, against the geometry
/// point at `baseline` spp with the same scene (shadow setting, shutter and
/// aperture).
fn sample(
    e: ErrorMeasure,
    r: &PointResult,
    results: &[PointResult],
    baseline: Option<u32>,
) -> (f64, f64) {
    let err = error_of(e, r);
    let Some(spp) = baseline else {
        return (err, f64::NAN);
    };
    let columns = super::report::scene_columns();
    let base = results.iter().find(|b| {
        b.renderer == Renderer::Geometry
            && b.spp == spp
            && columns.iter().all(|&c| b.axes.get(c) == r.axes.get(c))
    });
    match base {
        Some(b) => (err / error_of(e, b), r.frame_ms() / b.frame_ms()),
        None => (f64::NAN, f64::NAN),
    }
}

/// The score of one sample per study (NaN if any is missing or not positive where
/// a geometric mean is taken).
fn aggregate(samples: &[(f64, f64)], geometric: bool) -> Score {
    if samples.is_empty() {
        return Score {
            error: f64::NAN,
            time: f64::NAN,
        };
    }
    let n = samples.len() as f64;
    let mean = |f: &dyn Fn(&(f64, f64)) -> f64| -> f64 {
        if geometric {
            let logs: Option<Vec<f64>> = samples
                .iter()
                .map(|s| {
                    let v = f(s);
                    (v.is_finite() && v > 0.0).then(|| v.ln())
                })
                .collect();
            logs.map_or(f64::NAN, |l| (l.iter().sum::<f64>() / n).exp())
        } else if samples.iter().all(|s| f(s).is_finite()) {
            samples.iter().map(f).sum::<f64>() / n
        } else {
            f64::NAN
        }
    };
    Score {
        error: mean(&|s| s.0),
        time: mean(&|s| s.1),
    }
}

/// The score of setting `label` on the studies of `role`.
fn score_of(
    desc: &SelectDesc,
    studies: &[StudyResults],
    e: ErrorMeasure,
    role: Role,
    label: &dyn Fn(&StudyResults) -> Option<String>,
) -> Score {
    let mut samples = Vec::new();
    for s in studies.iter().filter(|s| s.role == role) {
        let Some(l) = label(s) else {
            return aggregate(&[], false);
        };
        let Some(r) = s.results.iter().find(|r| r.label == l) else {
            return aggregate(&[], false);
        };
        samples.push(sample(e, r, &s.results, desc.baseline_spp));
    }
    aggregate(&samples, desc.baseline_spp.is_some())
}

/// The texture settings every study has, by label, with their method; an error
/// names a study that lacks one (the studies share one sweep, so this is a bug or
/// an edited `points.csv`).
fn settings(studies: &[StudyResults]) -> Result<Vec<(String, Method)>> {
    let Some(first) = studies.first() else {
        return Ok(Vec::new());
    };
    let list: Vec<(String, Method)> = first
        .results
        .iter()
        .filter(|r| r.renderer == Renderer::Volume)
        .map(|r| (r.label.clone(), r.method))
        .collect();
    for s in &studies[1..] {
        if let Some((l, _)) = list
            .iter()
            .find(|(l, _)| !s.results.iter().any(|r| &r.label == l))
        {
            return Err(Error::input(format!(
                "study {} has no point {l:?}, which {} has; run with --fresh",
                s.name, first.name
            )));
        }
    }
    Ok(list)
}

/// For every error and every method (then any method): the setting with the best
/// train score among those within the time limit, and how it scores on test.
pub fn choose(desc: &SelectDesc, studies: &[StudyResults]) -> Result<Vec<Chosen>> {
    let list = settings(studies)?;
    let mut methods: Vec<Option<Method>> = methods_of(&studies[0].results)
        .into_iter()
        .map(Some)
        .collect();
    if methods.len() > 1 {
        methods.push(None);
    }
    let mut out = Vec::new();
    for &e in &desc.errors {
        let scores: Vec<(Score, Score)> = list
            .iter()
            .map(|(l, _)| {
                let f = |_: &StudyResults| Some(l.clone());
                (
                    score_of(desc, studies, e, Role::Train, &f),
                    score_of(desc, studies, e, Role::Test, &f),
                )
            })
            .collect();
        for &m in &methods {
            let eligible: Vec<usize> = (0..list.len())
                .filter(|&i| m.is_none_or(|m| list[i].1 == m))
                .filter(|&i| scores[i].0.error.is_finite() && scores[i].1.error.is_finite())
                .filter(|&i| {
                    desc.max_time_ratio
                        .is_none_or(|t| scores[i].0.time.is_finite() && scores[i].0.time <= t)
                })
                .collect();
            let best_by = |role: usize| {
                eligible.iter().copied().min_by(|&a, &b| {
                    let (x, y) = if role == 0 {
                        (scores[a].0.error, scores[b].0.error)
                    } else {
                        (scores[a].1.error, scores[b].1.error)
                    };
                    x.total_cmp(&y)
                })
            };
            let (Some(c), Some(b)) = (best_by(0), best_by(1)) else {
                continue;
            };
            let rank = 1 + eligible
                .iter()
                .filter(|&&i| scores[i].1.error < scores[c].1.error)
                .count();
            // The scene as shipped: with a method, each study's own point for it;
            // among every method, each study's own point for its scene's method.
            let shipped = |s: &StudyResults| -> Option<String> {
                match m {
                    Some(m) => s.shipped.iter().find(|x| x.0 == m)?.1.clone(),
                    None => s
                        .shipped
                        .iter()
                        .find(|x| Some(x.0) == s.scene_method)?
                        .1
                        .clone(),
                }
            };
            out.push(Chosen {
                error: e,
                method: m,
                candidates: eligible.len(),
                label: list[c].0.clone(),
                train: scores[c].0,
                test: scores[c].1,
                test_rank: rank,
                best_test_label: list[b].0.clone(),
                best_test: scores[b].1,
                shipped_train: score_of(desc, studies, e, Role::Train, &shipped),
                shipped_test: score_of(desc, studies, e, Role::Test, &shipped),
            });
        }
    }
    Ok(out)
}

/// A score for the tables (`-` for NaN).
fn fmt(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.3}")
    } else {
        "-".into()
    }
}

fn write(
    desc: &SelectDesc,
    opts: &StudyOptions,
    studies: &[StudyResults],
    chosen: &[Chosen],
) -> Result<()> {
    let out = &opts.out_dir;
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, &e))?;
    let list = settings(studies)?;
    // selection.csv: every setting, its scores, and its error in every study.
    let mut csv = String::from("label,method");
    for e in &desc.errors {
        let _ = write!(csv, ",{0}_train,{0}_test", e.name());
    }
    csv += ",time_train,time_test";
    for s in studies {
        for e in &desc.errors {
            let _ = write!(csv, ",{}:{}", s.name, e.name());
        }
    }
    csv += "\n";
    for (l, m) in &list {
        let _ = write!(csv, "\"{l}\",{}", method_name(*m));
        let f = |_: &StudyResults| Some(l.clone());
        let mut time = (f64::NAN, f64::NAN);
        for &e in &desc.errors {
            let tr = score_of(desc, studies, e, Role::Train, &f);
            let te = score_of(desc, studies, e, Role::Test, &f);
            time = (tr.time, te.time);
            let _ = write!(csv, ",{},{}", g(tr.error), g(te.error));
        }
        let _ = write!(csv, ",{},{}", g(time.0), g(time.1));
        for s in studies {
            let r = s.results.iter().find(|r| &r.label == l);
            for &e in &desc.errors {
                let v = r.map_or(f64::NAN, |r| error_of(e, r));
                let _ = write!(csv, ",{}", g(v));
            }
        }
        csv += "\n";
    }
    write_atomically(&out.join("selection.csv"), csv.as_bytes())?;
    write_atomically(
        &out.join("report.md"),
        super::report::no_value_words(&report(desc, studies, chosen)).as_bytes(),
    )
}

fn method_label(m: Option<Method>) -> &'static str {
    m.map_or("any method", method_name)
}

/// `report.md`: the choice per error and method, then every study's errors.
pub fn report(desc: &SelectDesc, studies: &[StudyResults], chosen: &[Chosen]) -> String {
    let mut md = format!("# Selection: {}\n\n", desc.name);
    let names = |role: Role| -> String {
        studies
            .iter()
            .filter(|s| s.role == role)
            .map(|s| s.name.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    };
    let _ = writeln!(
        md,
        "Chosen on (train): {}.\n\nScored on (test): {}.\n",
        names(Role::Train),
        names(Role::Test)
    );
    let what = match desc.baseline_spp {
        Some(spp) => format!(
            "A score is the error divided by the study's geometry point at {spp} spp, \
             geometric mean over the studies (below 1 beats it); time is the frame time \
             as a share of that point's, likewise"
        ),
        None => "A score is the mean error over the studies".to_string(),
    };
    let limit = desc.max_time_ratio.map_or(String::new(), |t| {
        format!(" Only settings at most {t} of the baseline's time on train are chosen.")
    });
    let _ = writeln!(
        md,
        "{what}. \"As shipped\" is each study's own scene (every swept axis at the scene \
         file's value).{limit}\n"
    );
    for &e in &desc.errors {
        let _ = writeln!(md, "## {}\n", e.name());
        table_head(
            &mut md,
            &[
                "method",
                "chosen on train",
                "train",
                "test",
                "time (test)",
                "rank on test",
                "best on test",
                "its test score",
                "as shipped: train / test",
            ],
        );
        for c in chosen.iter().filter(|c| c.error == e) {
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} | {} | {} of {} | {} | {} | {} / {} |",
                method_label(c.method),
                c.label,
                fmt(c.train.error),
                fmt(c.test.error),
                fmt(c.test.time),
                c.test_rank,
                c.candidates,
                c.best_test_label,
                fmt(c.best_test.error),
                fmt(c.shipped_train.error),
                fmt(c.shipped_test.error)
            );
        }
        md += "\n";
        // Every study: the baseline, as shipped, and each choice.
        let picks: Vec<&Chosen> = chosen.iter().filter(|c| c.error == e).collect();
        let mut head = vec!["study".to_string(), "role".to_string()];
        if let Some(spp) = desc.baseline_spp {
            head.push(format!("geometry {spp} spp"));
        }
        head.push("as shipped".into());
        for c in &picks {
            head.push(format!("{} chosen", method_label(c.method)));
        }
        table_head(&mut md, &head);
        for s in studies {
            let err_of = |label: Option<&str>| -> String {
                label
                    .and_then(|l| s.results.iter().find(|r| r.label == l))
                    .map_or("-".into(), |r| format!("{:.4}", error_of(e, r)))
            };
            let mut row = vec![s.name.clone(), s.role.name().to_string()];
            if let Some(spp) = desc.baseline_spp {
                let b = s
                    .results
                    .iter()
                    .find(|r| r.renderer == Renderer::Geometry && r.spp == spp);
                row.push(b.map_or("-".into(), |r| format!("{:.4}", error_of(e, r))));
            }
            // The scene's own method, or the one method swept.
            let own = s
                .shipped
                .iter()
                .find(|x| Some(x.0) == s.scene_method)
                .or(if s.shipped.len() == 1 {
                    s.shipped.first()
                } else {
                    None
                })
                .and_then(|x| x.1.clone());
            row.push(err_of(own.as_deref()));
            for c in &picks {
                row.push(err_of(Some(&c.label)));
            }
            let _ = writeln!(md, "| {} |", row.join(" | "));
        }
        md += "\n";
    }
    md += "Every setting's scores and errors: selection.csv. Each study's own report: \
           <study>/report.md.\n";
    md
}

impl SelectOutcome {
    /// The short summary printed at the end.
    pub fn summary(&self) -> String {
        let mut s = format!(
            "select: {} studies ({} point(s) measured now, {} kept from a previous run) into {}\n",
            self.studies.len(),
            self.measured,
            self.kept,
            self.out_dir.display()
        );
        let phases: Vec<String> = self
            .phases
            .iter()
            .map(|(n, d)| format!("{n} {:.1} s", d.as_secs_f64()))
            .collect();
        s += &format!("phases: {}\n", phases.join(", "));
        for c in &self.chosen {
            let _ = writeln!(
                s,
                "{} {}: {} (train {}, test {}, rank {} of {}; as shipped test {})",
                c.error.name(),
                method_label(c.method),
                c.label,
                fmt(c.train.error),
                fmt(c.test.error),
                c.test_rank,
                c.candidates,
                fmt(c.shipped_test.error)
            );
        }
        s += &format!("report: {}", self.out_dir.join("report.md").display());
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scores_are_geometric_means_of_ratios_or_plain_means() {
        let s = aggregate(&[(2.0, 0.1), (0.5, 0.4)], true);
        assert!((s.error - 1.0).abs() < 1e-12 && (s.time - 0.2).abs() < 1e-12);
        let s = aggregate(&[(2.0, 1.0), (0.5, 1.0)], false);
        assert!((s.error - 1.25).abs() < 1e-12);
        // A missing or non-positive ratio leaves no score, never a zero or a panic.
        assert!(aggregate(&[(2.0, 1.0), (0.0, 1.0)], true).error.is_nan());
        assert!(aggregate(&[(f64::NAN, 1.0)], false).error.is_nan());
        assert!(aggregate(&[], true).error.is_nan());
    }
}
