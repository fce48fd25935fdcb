//! Rendering on a farm (issue 14), through the binary as a farm runs it: several
//! `snowfall render` processes started at the same instant into one `--out` folder
//! (frame chunks, shards, claims), a claim holder killed or stopped while it holds a
//! frame, stale temporary files of dead workers, frame lists and the binary order,
//! `--shard auto` from Slurm's and Kubernetes' variables, `snowfall status`, and an
//! MTL edit that changes the scene. Every folder is checked against a single-process
//! render of the same scene: the same frame files, byte for byte, each once, no
//! temporary file, no claim, and the marker that a single process writes.

mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_snowfall"))
}

fn temp(name: &str) -> PathBuf {
    common::temp_dir("snowfall-farm", name)
}

/// The test scene: `common::SMALL` with `frames` frames of `width` x `height`.
fn scene_text(frames: u32, width: u32, height: u32) -> String {
    common::edit(
        common::SMALL,
        &[(
            "output",
            &format!("frames = {frames}\nwidth = {width}\nheight = {height}"),
        )],
    )
}

/// Writes `text` as `dir/name` and returns its path.
fn write_config(dir: &Path, name: &str, text: &str) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

/// `render CONFIG --out OUT EXTRA...` with `env` set, started (stdout and stderr piped).
fn spawn(config: &Path, out: &Path, extra: &[&str], env: &[(&str, &str)]) -> Child {
    bin()
        .arg("render")
        .arg(config)
        .arg("--out")
        .arg(out)
        .args(extra)
        // The test may itself run under a scheduler: only `env` counts.
        .env_remove("SLURM_ARRAY_TASK_ID")
        .env_remove("SLURM_ARRAY_TASK_MIN")
        .env_remove("SLURM_ARRAY_TASK_MAX")
        .env_remove("SLURM_ARRAY_TASK_STEP")
        .env_remove("SLURM_ARRAY_TASK_COUNT")
        .env_remove("JOB_COMPLETION_INDEX")
        .env_remove("SNOWFALL_SHARDS")
        .envs(env.iter().copied())
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// Runs `render` to its end.
fn run(config: &Path, out: &Path, extra: &[&str], env: &[(&str, &str)]) -> Output {
    spawn(config, out, extra, env).wait_with_output().unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Starts every command of `runs` at once (one after the other, before any is
/// waited for) and waits for all; each must exit 0. Returns their stderr.
fn all_at_once(config: &Path, out: &Path, runs: &[Vec<String>]) -> Vec<String> {
    let children: Vec<Child> = runs
        .iter()
        .map(|extra| {
            let extra: Vec<&str> = extra.iter().map(String::as_str).collect();
            spawn(config, out, &extra, &[])
        })
        .collect();
    let outputs: Vec<Output> = children
        .into_iter()
        .map(|c| c.wait_with_output().unwrap())
        .collect();
    for (extra, o) in runs.iter().zip(&outputs) {
        assert!(
            o.status.success(),
            "render {extra:?} exited {:?}: {}",
            o.status.code(),
            stderr(o)
        );
    }
    outputs.iter().map(stderr).collect()
}

/// Every file under `dir` (relative paths, `/`-separated), with its bytes.
fn tree(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let rel = p
                    .strip_prefix(dir)
                    .unwrap()
                    .to_string_lossy()
                    .replace('\\', "/");
                out.insert(rel, std::fs::read(&p).unwrap());
            }
        }
    }
    out
}

/// The frame numbers a run rendered (not those it kept), from its progress lines
/// (`frame N (i/n) S s -> PATH`; a kept frame's line says `complete, kept`).
fn rendered(stderr: &str) -> Vec<u32> {
    stderr
        .lines()
        .filter(|l| l.starts_with("frame ") && l.contains(" s -> ") && !l.contains("kept"))
        .map(|l| l.split_whitespace().nth(1).unwrap().parse().unwrap())
        .collect()
}

/// The frame numbers a run passed over as complete.
fn kept(stderr: &str) -> Vec<u32> {
    stderr
        .lines()
        .filter(|l| l.starts_with("frame ") && l.contains("complete, kept"))
        .map(|l| l.split_whitespace().nth(1).unwrap().parse().unwrap())
        .collect()
}

/// Asserts that `out` holds exactly what the single-process render `reference`
/// holds: the same files (frames and marker), byte for byte, so no temporary file
/// and no claim either.
fn assert_same_as(out: &Path, reference: &Path) {
    let (got, want) = (tree(out), tree(reference));
    let names = |t: &BTreeMap<String, Vec<u8>>| t.keys().cloned().collect::<Vec<_>>();
    assert_eq!(names(&got), names(&want), "the files of {}", out.display());
    for (name, bytes) in &want {
        assert!(
            got[name] == *bytes,
            "{name} differs from the single-process render"
        );
    }
    // The marker was made once: one name for it, with no link left of a temporary.
    use std::os::unix::fs::MetadataExt;
    let marker = std::fs::metadata(out.join(".snowfall-scene")).unwrap();
    assert_eq!(marker.nlink(), 1);
}

/// A single-process render of `config` into `dir/reference`.
fn reference(config: &Path, dir: &Path) -> PathBuf {
    let out = dir.join("reference");
    let o = run(config, &out, &[], &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    out
}

/// Environment variables a run is given.
type Env<'a> = &'a [(&'a str, &'a str)];

fn strings(v: &[&str]) -> Vec<String> {
    v.iter().map(|s| s.to_string()).collect()
}

#[test]
fn frame_chunks_started_at_once_share_one_folder() {
    // The issue's report: three `--frames` chunks started at the same moment into one
    // folder; two of them failed on the marker, 3 trials of 3. Here, 5 trials.
    let dir = temp("chunks");
    let config = write_config(&dir, "s.toml", &scene_text(12, 96, 72));
    let reference = reference(&config, &dir);
    for trial in 0..5 {
        let out = dir.join(format!("out{trial}"));
        let logs = all_at_once(
            &config,
            &out,
            &[
                strings(&["--frames", "0..4"]),
                strings(&["--frames", "4..8"]),
                strings(&["--frames", "8..12"]),
            ],
        );
        assert_same_as(&out, &reference);
        let mut all: Vec<u32> = logs.iter().flat_map(|l| rendered(l)).collect();
        all.sort_unstable();
        assert_eq!(all, (0..12).collect::<Vec<_>>(), "each frame rendered once");
    }
}

#[test]
fn eight_shards_started_at_once_render_each_frame_once() {
    let dir = temp("shards");
    let config = write_config(&dir, "s.toml", &scene_text(20, 96, 72));
    let reference = reference(&config, &dir);
    for count in [3u32, 8] {
        let out = dir.join(format!("out{count}"));
        let runs: Vec<Vec<String>> = (0..count)
            .map(|i| vec!["--shard".into(), format!("{i}/{count}")])
            .collect();
        let logs = all_at_once(&config, &out, &runs);
        assert_same_as(&out, &reference);
        for (i, log) in logs.iter().enumerate() {
            let want: Vec<u32> = (0..20).filter(|k| k % count == i as u32).collect();
            assert_eq!(rendered(log), want, "shard {i}/{count}");
        }
    }
}

#[test]
fn claims_started_at_once_render_each_frame_once() {
    let dir = temp("claims");
    let config = write_config(&dir, "s.toml", &scene_text(24, 96, 72));
    let reference = reference(&config, &dir);
    for (trial, workers) in [4usize, 8, 6].into_iter().enumerate() {
        let out = dir.join(format!("out{trial}"));
        let runs = vec![strings(&["--claim", "--threads", "1"]); workers];
        let logs = all_at_once(&config, &out, &runs);
        // No claim is left (the folder of claims goes with the last one out), no
        // temporary file: exactly the single-process render's files.
        assert_same_as(&out, &reference);
        let mut all: Vec<u32> = logs.iter().flat_map(|l| rendered(l)).collect();
        all.sort_unstable();
        assert_eq!(
            all,
            (0..24).collect::<Vec<_>>(),
            "{workers} workers: no lease ran out, so each frame is rendered by exactly one"
        );
        for log in &logs {
            assert!(log.contains("claims: "), "{log}");
        }
    }
}

/// Waits until `child` has rendered a frame and holds the claim of the next one;
/// returns that claim's name. The child's stderr is read from `log`.
fn wait_for_a_held_claim(out: &Path, log: &Path, child: &mut Child) -> String {
    let deadline = Instant::now() + Duration::from_secs(120);
    loop {
        assert!(
            child.try_wait().unwrap().is_none(),
            "the worker ended early"
        );
        let text = std::fs::read_to_string(log).unwrap_or_default();
        let claims: Vec<String> = std::fs::read_dir(out.join(".claims"))
            .map(|d| {
                d.flatten()
                    .map(|e| e.file_name().to_string_lossy().into_owned())
                    .filter(|n| !n.starts_with('.'))
                    .collect()
            })
            .unwrap_or_default();
        let holder_text = claims
            .first()
            .and_then(|c| std::fs::read_to_string(out.join(".claims").join(c)).ok())
            .unwrap_or_default();
        if !rendered(&text).is_empty() && claims.len() == 1 && holder_text.contains("token = ") {
            return claims[0].clone();
        }
        assert!(Instant::now() < deadline, "no claim held: {text}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// A worker whose stderr goes to `log` (so it can be read while it runs).
fn spawn_logged(config: &Path, out: &Path, extra: &[&str], log: &Path) -> Child {
    bin()
        .arg("render")
        .arg(config)
        .arg("--out")
        .arg(out)
        .args(extra)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(log).unwrap())
        .spawn()
        .unwrap()
}

/// A scene whose frames take a while on one thread, so that a worker can be caught
/// in the middle of one.
fn slow_scene(dir: &Path) -> PathBuf {
    write_config(dir, "slow.toml", &scene_text(6, 480, 360))
}

#[test]
fn a_killed_claim_holder_s_frame_is_taken_over() {
    let dir = temp("killed");
    let config = slow_scene(&dir);
    let reference = reference(&config, &dir);
    let out = dir.join("out");
    let log = dir.join("w1.log");
    let mut w1 = spawn_logged(&config, &out, &["--claim", "--threads", "1"], &log);
    let held = wait_for_a_held_claim(&out, &log, &mut w1);
    // kill -9 in the middle of a frame: its claim stays behind, naming a process of
    // this host that no longer runs, and is taken over at once (not after the lease
    // of 120 s).
    w1.kill().unwrap();
    w1.wait().unwrap();
    let first = rendered(&std::fs::read_to_string(&log).unwrap());
    assert!(dir.join("out/.claims").join(&held).exists());
    let t = Instant::now();
    let o = run(&config, &out, &["--claim", "--threads", "1"], &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(t.elapsed() < Duration::from_secs(60), "{:?}", t.elapsed());
    let second = rendered(&stderr(&o));
    let held: u32 = held.parse().unwrap();
    assert!(second.contains(&held), "{held} in {second:?}");
    let mut all = [first.clone(), second].concat();
    all.sort_unstable();
    assert_eq!(all, (0..6).collect::<Vec<_>>(), "first run: {first:?}");
    // What the killed worker was writing, if anything, was cleaned up as stale.
    assert_same_as(&out, &reference);
}

/// Sends `signal` (`STOP`, `CONT`) to process `pid`.
fn signal(pid: u32, signal: &str) {
    let ok = Command::new("kill")
        .arg(format!("-{signal}"))
        .arg(pid.to_string())
        .status()
        .unwrap()
        .success();
    assert!(ok, "kill -{signal} {pid}");
}

#[test]
fn a_stopped_claim_holder_loses_its_claim_when_the_lease_runs_out() {
    // A holder that still runs but no longer works (a stopped process; a machine that
    // fell off the network looks the same from elsewhere) stops touching its claim;
    // after the lease another worker takes the frame over.
    let dir = temp("stopped");
    let config = slow_scene(&dir);
    let reference = reference(&config, &dir);
    let out = dir.join("out");
    let log = dir.join("w1.log");
    let lease = 2.0;
    let args = ["--claim", "--threads", "1", "--lease", "2"];
    let mut w1 = spawn_logged(&config, &out, &args, &log);
    let held = wait_for_a_held_claim(&out, &log, &mut w1);
    signal(w1.id(), "STOP");
    let first = rendered(&std::fs::read_to_string(&log).unwrap());
    let t = Instant::now();
    let o = run(&config, &out, &args, &[]);
    let took = t.elapsed().as_secs_f64();
    assert!(o.status.success(), "{}", stderr(&o));
    let second = rendered(&stderr(&o));
    let held: u32 = held.parse().unwrap();
    assert!(second.contains(&held), "{held} in {second:?}");
    assert!(
        took >= lease * 0.5,
        "the claim was taken over after {took:.2} s, before its lease of {lease} s ran out"
    );
    assert!(
        !first.iter().any(|k| second.contains(k)),
        "{first:?} {second:?}"
    );
    // The stopped worker is a live process: the second run left its temporary file,
    // if it was writing one, alone. Now it dies, and the next run cleans up.
    w1.kill().unwrap();
    w1.wait().unwrap();
    let o = run(&config, &out, &["--resume"], &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(rendered(&stderr(&o)), Vec::<u32>::new());
    assert_same_as(&out, &reference);
}

#[test]
fn stale_temporaries_of_dead_workers_go_and_live_ones_stay() {
    let dir = temp("stale");
    let config = write_config(&dir, "s.toml", &scene_text(4, 64, 48));
    let out = dir.join("out");
    let o = run(&config, &out, &[], &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let host = snowfall::film::host_name();
    let mut live = Command::new("sleep").arg("60").spawn().unwrap();
    let mut dead = Command::new("true").spawn().unwrap();
    dead.wait().unwrap();
    let (live_pid, dead_pid) = (live.id(), dead.id());
    let old = std::time::SystemTime::now() - Duration::from_secs(3600);
    let files = [
        (
            format!(".frame_0001.png~{host}~{live_pid}~0.partial"),
            false,
            true,
        ),
        (
            format!(".frame_0002.png~{host}~{dead_pid}~0.partial"),
            false,
            false,
        ),
        (
            format!(".frame_0002.png~{host}~{live_pid}~1.partial"),
            true,
            false,
        ),
        (
            ".frame_0003.png~node-9~41~0.partial".to_string(),
            false,
            true,
        ),
        (
            ".frame_0003.png~node-9~42~0.partial".to_string(),
            true,
            false,
        ),
        (".frame_0000.png.partial".to_string(), false, false),
        (
            format!("..snowfall-scene~{host}~{dead_pid}~3.partial"),
            false,
            false,
        ),
    ];
    for (name, aged, _) in &files {
        let path = out.join(name);
        std::fs::write(&path, b"half a frame").unwrap();
        if *aged {
            std::fs::File::options()
                .write(true)
                .open(&path)
                .unwrap()
                .set_modified(old)
                .unwrap();
        }
    }
    let o = run(&config, &out, &["--resume"], &[]);
    live.kill().unwrap();
    live.wait().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("removed 5 stale temporary file(s)"),
        "{}",
        stderr(&o)
    );
    for (name, _, stays) in &files {
        assert_eq!(out.join(name).exists(), *stays, "{name}");
    }
}

#[test]
fn frame_lists_and_the_binary_order() {
    let dir = temp("lists");
    let text = common::edit(&scene_text(12, 64, 48), &[("output", "first_frame = 1001")]);
    let config = write_config(&dir, "s.toml", &text);
    let frames_of = |out: &Path| -> Vec<String> {
        tree(out)
            .into_keys()
            .filter(|n| n.starts_with("frame_"))
            .collect()
    };
    let out = dir.join("list");
    let o = run(
        &config,
        &out,
        &["--frames", "1001..1007:2,1006,1010.."],
        &[],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(
        rendered(&stderr(&o)),
        vec![1001, 1003, 1005, 1006, 1010, 1011, 1012]
    );
    assert_eq!(
        frames_of(&out),
        [1001, 1003, 1005, 1006, 1010, 1011, 1012]
            .map(|k| format!("frame_{k:04}.png"))
            .to_vec()
    );
    let out = dir.join("binary");
    let o = run(&config, &out, &["--order", "binary"], &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(
        rendered(&stderr(&o)),
        vec![1001, 1012, 1006, 1003, 1009, 1002, 1004, 1007, 1010, 1005, 1008, 1011]
    );
    // Shards take their share of the list in render order.
    let out = dir.join("binary-shard");
    let o = run(&config, &out, &["--order", "binary", "--shard", "1/3"], &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(rendered(&stderr(&o)), vec![1012, 1009, 1007, 1008]);
    // The frames are those of a whole render, byte for byte.
    let whole = reference(&config, &dir);
    for (name, bytes) in tree(&dir.join("binary")) {
        assert!(tree(&whole)[&name] == bytes, "{name}");
    }
}

#[test]
fn shard_auto_reads_slurm_and_kubernetes() {
    let dir = temp("auto");
    let config = write_config(&dir, "s.toml", &scene_text(10, 64, 48));
    let cases: [(Env, &str, Vec<u32>); 4] = [
        (
            &[
                ("SLURM_ARRAY_TASK_ID", "1"),
                ("SLURM_ARRAY_TASK_MIN", "0"),
                ("SLURM_ARRAY_TASK_MAX", "3"),
                ("SLURM_ARRAY_TASK_COUNT", "4"),
            ],
            "auto",
            vec![1, 5, 9],
        ),
        (
            // sbatch --array=10-20:5 runs tasks 10, 15, 20: 15 is the second of 3.
            &[
                ("SLURM_ARRAY_TASK_ID", "15"),
                ("SLURM_ARRAY_TASK_MIN", "10"),
                ("SLURM_ARRAY_TASK_MAX", "20"),
                ("SLURM_ARRAY_TASK_STEP", "5"),
            ],
            "auto",
            vec![1, 4, 7],
        ),
        (
            &[("JOB_COMPLETION_INDEX", "0"), ("SNOWFALL_SHARDS", "4")],
            "auto",
            vec![0, 4, 8],
        ),
        (&[("JOB_COMPLETION_INDEX", "2")], "auto/3", vec![2, 5, 8]),
    ];
    for (i, (env, flag, want)) in cases.into_iter().enumerate() {
        let out = dir.join(format!("out{i}"));
        let o = run(&config, &out, &["--shard", flag], env);
        assert!(o.status.success(), "{env:?}: {}", stderr(&o));
        assert_eq!(rendered(&stderr(&o)), want, "{env:?}");
    }
}

#[test]
fn bad_farm_flags_are_one_line_naming_the_flag_or_variable() {
    let dir = temp("bad");
    let config = write_config(&dir, "s.toml", &scene_text(10, 64, 48));
    let cases: Vec<(Vec<&str>, Env, &str)> = vec![
        (vec!["--frames", "0..10:0"], &[], "--frames: "),
        (vec!["--frames", "3,,4"], &[], "--frames: "),
        (vec!["--frames", "5..20"], &[], "--frames: "),
        (vec!["--order", "sideways"], &[], "--order: "),
        (vec!["--shard", "4/4"], &[], "--shard: "),
        (vec!["--shard", "1"], &[], "--shard: "),
        (
            vec!["--shard", "auto"],
            &[],
            "--shard auto: neither SLURM_ARRAY_TASK_ID",
        ),
        (
            vec!["--shard", "auto"],
            &[
                ("SLURM_ARRAY_TASK_ID", "7"),
                ("SLURM_ARRAY_TASK_MIN", "0"),
                ("SLURM_ARRAY_TASK_MAX", "3"),
            ],
            "SLURM_ARRAY_TASK_ID=7",
        ),
        (
            vec!["--shard", "auto"],
            &[("SLURM_ARRAY_TASK_ID", "1"), ("SLURM_ARRAY_TASK_MAX", "3")],
            "SLURM_ARRAY_TASK_MIN",
        ),
        (
            vec!["--shard", "auto"],
            &[("JOB_COMPLETION_INDEX", "1")],
            "SNOWFALL_SHARDS",
        ),
        (
            vec!["--shard", "auto"],
            &[("JOB_COMPLETION_INDEX", "x"), ("SNOWFALL_SHARDS", "4")],
            "JOB_COMPLETION_INDEX",
        ),
        (
            vec!["--shard", "auto/2"],
            &[("JOB_COMPLETION_INDEX", "1"), ("SNOWFALL_SHARDS", "4")],
            "SNOWFALL_SHARDS=4",
        ),
        (vec!["--lease", "0"], &[], "--lease: "),
        (vec!["--claim", "--lease", "soon"], &[], "--lease: "),
        (vec!["--claim", "--shard", "0/2"], &[], "--claim: "),
    ];
    for (i, (args, env, says)) in cases.into_iter().enumerate() {
        let out = dir.join(format!("out{i}"));
        let o = run(&config, &out, &args, env);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?} {env:?}: {e}");
        assert_eq!(e.lines().count(), 1, "{args:?} {env:?}: one line: {e}");
        assert!(
            e.starts_with("error: ") && e.contains(says),
            "{args:?}: {e}"
        );
        assert!(!out.exists(), "{args:?}: nothing written");
    }
}

/// `snowfall status DIR --json`: its exit code and its JSON.
fn status_json(dir: &Path) -> (i32, serde_json::Value) {
    let o = bin().arg("status").arg(dir).arg("--json").output().unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    let v: serde_json::Value = serde_json::from_str(&text)
        .unwrap_or_else(|e| panic!("{e}: {text} {}", String::from_utf8_lossy(&o.stderr)));
    (o.status.code().unwrap(), v)
}

/// Checks the JSON of `status` against its schema (docs/guide.md, "Rendering on a
/// farm"): every key, of its type, and the counts consistent with the files.
fn check_schema(v: &serde_json::Value) {
    use serde_json::Value;
    let o = v.as_object().unwrap();
    let mut keys: Vec<&str> = o.keys().map(String::as_str).collect();
    keys.sort_unstable();
    assert_eq!(
        keys,
        [
            "claims",
            "complete",
            "counts",
            "dir",
            "expected",
            "files",
            "first_frame",
            "frames",
            "hash",
            "pattern",
            "same_version",
            "scene",
            "schema",
            "version"
        ]
    );
    assert_eq!(v["schema"], "snowfall-status-1");
    for k in ["dir", "scene", "hash", "version", "pattern"] {
        assert!(v[k].is_string(), "{k}");
    }
    assert_eq!(v["hash"].as_str().unwrap().len(), 16);
    for k in ["first_frame", "frames", "expected"] {
        assert!(v[k].is_u64(), "{k}");
    }
    assert!(v["complete"].is_boolean() && v["same_version"].is_boolean());
    let files = v["files"].as_array().unwrap();
    assert_eq!(files.len() as u64, v["expected"].as_u64().unwrap());
    let counts = v["counts"].as_object().unwrap();
    for state in ["done", "missing", "corrupt", "untrusted"] {
        let n = files.iter().filter(|f| f["state"] == state).count() as u64;
        assert_eq!(counts[state].as_u64(), Some(n), "{state}");
    }
    assert_eq!(counts.len(), 5);
    for f in files {
        let f = f.as_object().unwrap();
        assert_eq!(f.len(), 4);
        assert!(f["number"].is_u64() && f["file"].is_string());
        assert!(f["method"].is_null() || f["method"].is_string());
        assert!(["done", "missing", "corrupt", "untrusted"].contains(&f["state"].as_str().unwrap()));
    }
    let claims = v["claims"].as_array().unwrap();
    assert_eq!(counts["claimed"].as_u64(), Some(claims.len() as u64));
    for c in claims {
        let c = c.as_object().unwrap();
        assert_eq!(c.len(), 7);
        assert!(c["name"].is_string() && c["idle_s"].is_number() && c["expired"].is_boolean());
        for k in ["host", "pid", "since", "lease_s"] {
            assert!(
                c[k].is_null() || matches!(c[k], Value::String(_) | Value::Number(_)),
                "{k}"
            );
        }
    }
    assert_eq!(
        v["complete"].as_bool().unwrap(),
        counts["done"] == v["expected"]
    );
}

#[test]
fn status_reports_complete_partial_corrupt_and_claimed_folders() {
    let dir = temp("status");
    let config = write_config(&dir, "s.toml", &scene_text(6, 64, 48));
    let out = dir.join("out");
    let o = run(&config, &out, &["--frames", "0..4"], &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    // Partial: frames 4 and 5 missing; exit 3.
    let (code, v) = status_json(&out);
    check_schema(&v);
    assert_eq!(code, 3);
    assert_eq!(v["counts"]["done"], 4);
    assert_eq!(v["counts"]["missing"], 2);
    assert_eq!(v["scene"], "small");
    assert_eq!(
        (v["frames"].as_u64(), v["expected"].as_u64()),
        (Some(6), Some(6))
    );
    let text = bin().arg("status").arg(&out).output().unwrap();
    assert_eq!(text.status.code(), Some(3));
    let text = String::from_utf8_lossy(&text.stdout).into_owned();
    assert!(text.contains("missing: 2 (4..6)"), "{text}");
    assert!(text.contains("complete: no"), "{text}");
    // Complete: exit 0.
    let o = run(&config, &out, &["--resume"], &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let (code, v) = status_json(&out);
    check_schema(&v);
    assert_eq!((code, v["complete"].as_bool()), (0, Some(true)));
    assert_eq!(v["counts"]["done"], 6);
    // Corrupt: a truncated frame; and a claim of another host.
    let f = out.join("frame_0002.png");
    let bytes = std::fs::read(&f).unwrap();
    std::fs::write(&f, &bytes[..bytes.len() / 2]).unwrap();
    std::fs::create_dir_all(out.join(".claims")).unwrap();
    std::fs::write(
        out.join(".claims/0005"),
        "host = node-3\npid = 41235\nstarted = 1765958400.125\nlease = 120\ntoken = node-3~41235~1~0\n",
    )
    .unwrap();
    let (code, v) = status_json(&out);
    check_schema(&v);
    assert_eq!(code, 3);
    assert_eq!(v["counts"]["corrupt"], 1);
    assert_eq!(v["files"][2]["state"], "corrupt");
    assert_eq!(v["claims"][0]["host"], "node-3");
    assert_eq!(v["claims"][0]["pid"], 41235);
    assert_eq!(v["claims"][0]["name"], "0005");
    // Frames of another build are not trusted.
    std::fs::write(&f, &bytes).unwrap();
    std::fs::remove_dir_all(out.join(".claims")).unwrap();
    let marker = std::fs::read_to_string(out.join(".snowfall-scene")).unwrap();
    let mut other = snowfall::output::Marker::parse(&marker).unwrap();
    other.shot.as_mut().unwrap().version = "0.0.1 (commit 000000000000)".to_string();
    let other = other.to_text();
    std::fs::write(out.join(".snowfall-scene"), other).unwrap();
    let (code, v) = status_json(&out);
    check_schema(&v);
    assert_eq!(code, 3);
    assert_eq!(v["same_version"], false);
    assert_eq!(v["counts"]["untrusted"], 6);
    // Not a render's folder: one line, exit 2.
    let o = bin().arg("status").arg(&dir).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert_eq!(e.lines().count(), 1, "{e}");
    assert!(e.contains(".snowfall-scene"), "{e}");
}

#[test]
fn an_mtl_edit_invalidates_the_frames() {
    let dir = temp("mtl");
    std::fs::write(dir.join("m.mtl"), "newmtl blue\nKd 0.1 0.2 0.9\n").unwrap();
    std::fs::write(
        dir.join("plate.obj"),
        "mtllib m.mtl\nusemtl blue\nv -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nf 1 2 3 4\n",
    )
    .unwrap();
    let text = scene_text(3, 64, 48)
        + "\n[[object]]\nshape = \"obj\"\npath = \"plate.obj\"\nposition = [0.0, 0.0, 0.2]\nsize_mm = 30\n";
    let config = write_config(&dir, "s.toml", &text);
    let out = dir.join("out");
    let o = run(&config, &out, &[], &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let before = tree(&out);
    // The same MTL: --resume keeps every frame.
    let o = run(&config, &out, &["--resume"], &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(kept(&stderr(&o)), vec![0, 1, 2]);
    // Another colour: the folder is another scene's now; --resume refuses it.
    std::fs::write(dir.join("m.mtl"), "newmtl blue\nKd 0.9 0.2 0.1\n").unwrap();
    let o = run(&config, &out, &["--resume"], &[]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--out"), "{}", stderr(&o));
    let o = run(&config, &out, &["--resume", "--force"], &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(rendered(&stderr(&o)), vec![0, 1, 2]);
    let after = tree(&out);
    assert!(
        after["frame_0000.png"] != before["frame_0000.png"],
        "the new colour shows"
    );
}

#[test]
fn the_marker_is_made_exactly_once_among_many_writers() {
    let dir = temp("marker");
    let desc = common::scene(&scene_text(4, 64, 48));
    let marker = snowfall::output::Marker::of(&desc);
    for _ in 0..20 {
        let _ = std::fs::remove_file(dir.join(".snowfall-scene"));
        let barrier = std::sync::Barrier::new(8);
        let made: usize = std::thread::scope(|s| {
            let handles: Vec<_> = (0..8)
                .map(|_| {
                    s.spawn(|| {
                        barrier.wait();
                        marker.create_once(&dir).unwrap() as usize
                    })
                })
                .collect();
            handles.into_iter().map(|h| h.join().unwrap()).sum()
        });
        assert_eq!(made, 1);
        assert_eq!(
            std::fs::read_to_string(dir.join(".snowfall-scene")).unwrap(),
            marker.to_text()
        );
        assert_eq!(tree(&dir).len(), 1, "no temporary left");
    }
}

/// A strict reader of the YAML that farm/k8s/render-job.yaml is written in: block
/// mappings and sequences by indentation (spaces), `- key: value` items, flow
/// sequences of scalars, plain and double-quoted scalars, comments, and documents
/// split by `---`. Anything else (tabs, anchors, tags, block scalars, flow mappings,
/// a duplicate key, an indentation it cannot place) is an error, so the test fails
/// on a manifest it does not understand instead of reading it wrongly.
mod yaml {
    #[derive(Debug, Clone, PartialEq)]
    pub enum Value {
        Map(Vec<(String, Value)>),
        Seq(Vec<Value>),
        /// A scalar, and whether it was quoted (`"4"` is a string, `4` a number).
        Scalar(String, bool),
    }

    impl Value {
        pub fn get(&self, key: &str) -> &Value {
            match self {
                Value::Map(m) => m
                    .iter()
                    .find(|(k, _)| k == key)
                    .map(|(_, v)| v)
                    .unwrap_or_else(|| panic!("no key {key} in {self:?}")),
                _ => panic!("{key}: not a mapping: {self:?}"),
            }
        }
        pub fn path(&self, keys: &str) -> &Value {
            keys.split('.').fold(self, |v, k| v.get(k))
        }
        pub fn str(&self) -> &str {
            match self {
                Value::Scalar(s, _) => s,
                _ => panic!("not a scalar: {self:?}"),
            }
        }
        /// A number: an unquoted whole scalar.
        pub fn int(&self) -> u64 {
            match self {
                Value::Scalar(s, false) => {
                    s.parse().unwrap_or_else(|_| panic!("{s}: not a number"))
                }
                _ => panic!("not an unquoted number: {self:?}"),
            }
        }
        pub fn seq(&self) -> &[Value] {
            match self {
                Value::Seq(v) => v,
                _ => panic!("not a sequence: {self:?}"),
            }
        }
    }

    /// The documents of `text`.
    pub fn parse(text: &str) -> Result<Vec<Value>, String> {
        let mut docs = Vec::new();
        let mut lines: Vec<(usize, String)> = Vec::new();
        for (n, raw) in text.lines().enumerate() {
            if raw.contains('\t') {
                return Err(format!("line {}: a tab", n + 1));
            }
            if raw.trim_end() == "---" {
                docs.push(std::mem::take(&mut lines));
                continue;
            }
            let line = strip_comment(raw);
            if line.trim().is_empty() {
                continue;
            }
            let indent = line.len() - line.trim_start().len();
            lines.push((indent, line.trim().to_string()));
        }
        docs.push(lines);
        docs.into_iter()
            .filter(|d| !d.is_empty())
            .map(|mut d| {
                let mut i = 0;
                let v = block(&mut d, &mut i, 0)?;
                if i != d.len() {
                    return Err(format!("cannot place {:?}", d[i]));
                }
                Ok(v)
            })
            .collect()
    }

    /// `line` without its comment (a `#` at its start or after a space, outside quotes).
    fn strip_comment(line: &str) -> &str {
        let mut quoted = false;
        let mut prev = ' ';
        for (i, c) in line.char_indices() {
            match c {
                '"' => quoted = !quoted,
                '#' if !quoted && prev == ' ' => return &line[..i],
                _ => {}
            }
            prev = c;
        }
        line
    }

    /// The block at `indent` starting at line `i`.
    fn block(lines: &mut [(usize, String)], i: &mut usize, indent: usize) -> Result<Value, String> {
        let (first, text) = lines[*i].clone();
        if first != indent {
            return Err(format!("{text:?}: indented {first}, expected {indent}"));
        }
        if text == "-" || text.starts_with("- ") {
            let mut items = Vec::new();
            while *i < lines.len() && lines[*i].0 == indent && lines[*i].1.starts_with('-') {
                let rest = lines[*i].1[1..].trim().to_string();
                if rest.is_empty() {
                    *i += 1;
                    items.push(block(
                        lines,
                        i,
                        lines.get(*i).map_or(0, |l| l.0).max(indent + 1),
                    )?);
                } else if key_value(&rest).is_some() {
                    // `- key: value`: a mapping whose keys stand two columns in.
                    lines[*i] = (indent + 2, rest);
                    items.push(block(lines, i, indent + 2)?);
                } else {
                    items.push(scalar(&rest)?);
                    *i += 1;
                }
            }
            return Ok(Value::Seq(items));
        }
        let mut map: Vec<(String, Value)> = Vec::new();
        while *i < lines.len() && lines[*i].0 == indent {
            let text = lines[*i].1.clone();
            let Some((key, rest)) = key_value(&text) else {
                return Err(format!("{text:?}: not `key: value`"));
            };
            if map.iter().any(|(k, _)| *k == key) {
                return Err(format!("duplicate key {key}"));
            }
            *i += 1;
            let value = if !rest.is_empty() {
                scalar(&rest)?
            } else {
                match lines.get(*i) {
                    Some((n, _)) if *n > indent => {
                        let n = *n;
                        block(lines, i, n)?
                    }
                    Some((n, t)) if *n == indent && t.starts_with('-') => block(lines, i, indent)?,
                    _ => return Err(format!("{key}: no value")),
                }
            };
            map.push((key, value));
        }
        if *i < lines.len() && lines[*i].0 > indent {
            return Err(format!("{:?}: indented too far", lines[*i].1));
        }
        Ok(Value::Map(map))
    }

    /// `key: value` (the value possibly empty), with a plain key.
    fn key_value(text: &str) -> Option<(String, String)> {
        let (key, rest) = if let Some(k) = text.strip_suffix(':') {
            (k, "")
        } else {
            text.split_once(": ")?
        };
        let plain = |c: char| c.is_ascii_alphanumeric() || "_-./".contains(c);
        (!key.is_empty() && key.chars().all(plain))
            .then(|| (key.to_string(), rest.trim().to_string()))
    }

    fn scalar(text: &str) -> Result<Value, String> {
        if let Some(inner) = text.strip_prefix('[') {
            let inner = inner
                .strip_suffix(']')
                .ok_or_else(|| format!("{text:?}: an unclosed flow sequence"))?;
            let mut items = Vec::new();
            let mut rest = inner.trim();
            while !rest.is_empty() {
                let (item, after) = if rest.starts_with('"') {
                    let end =
                        closing_quote(rest).ok_or_else(|| format!("{text:?}: unclosed quote"))?;
                    (&rest[..=end], rest[end + 1..].trim_start())
                } else {
                    match rest.find(',') {
                        Some(c) => (rest[..c].trim(), &rest[c..]),
                        None => (rest.trim(), ""),
                    }
                };
                items.push(scalar(item)?);
                rest = match after.strip_prefix(',') {
                    Some(a) => a.trim_start(),
                    None if after.is_empty() => "",
                    None => return Err(format!("{text:?}: expected a comma")),
                };
            }
            return Ok(Value::Seq(items));
        }
        if text.starts_with('"') {
            let end = closing_quote(text).ok_or_else(|| format!("{text:?}: unclosed quote"))?;
            if end != text.len() - 1 {
                return Err(format!("{text:?}: text after the quote"));
            }
            let inner = &text[1..end];
            if inner.contains('\\') {
                return Err(format!("{text:?}: escapes are not read here"));
            }
            return Ok(Value::Scalar(inner.to_string(), true));
        }
        if text.starts_with(['&', '*', '!', '|', '>', '{', '\'', '%', '@', '`'])
            || text.contains(": ")
        {
            return Err(format!("{text:?}: not a plain scalar this reader takes"));
        }
        Ok(Value::Scalar(text.to_string(), false))
    }

    fn closing_quote(text: &str) -> Option<usize> {
        text[1..].find('"').map(|i| i + 1)
    }

    #[test]
    fn the_reader_is_strict() {
        let v = parse("a:\n  b: 1\n  c: [\"x\", y]\nd:\n- e: \"2\"\n  f: g\n- h\n").unwrap();
        assert_eq!(v.len(), 1);
        assert_eq!(v[0].path("a.b").int(), 1);
        assert_eq!(v[0].path("a.c").seq()[1].str(), "y");
        assert_eq!(
            v[0].get("d").seq()[0].get("e"),
            &Value::Scalar("2".into(), true)
        );
        assert_eq!(v[0].get("d").seq()[1].str(), "h");
        for bad in [
            "a: 1\na: 2\n",
            "a:\n\tb: 1\n",
            "a: &x 1\n",
            "a: |\n  t\n",
            "a: {b: 1}\n",
            "a:\n    b: 1\n  c: 2\n",
            "a: [1, 2\n",
        ] {
            assert!(parse(bad).is_err(), "{bad:?}");
        }
    }
}

/// The `snowfall render` command line of farm/slurm/render.sbatch in shard mode (what
/// the Slurm self-test submits), its words after `render`: `$CONFIG`, `--out`, `$OUT`,
/// and the flags.
fn sbatch_shard_command() -> Vec<String> {
    let script = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("farm/slurm/render.sbatch"),
    )
    .unwrap();
    let lines: Vec<&str> = script
        .lines()
        .filter(|l| l.trim_start().starts_with("exec \"$SNOWFALL\" render "))
        .filter(|l| l.contains("--shard"))
        .collect();
    assert_eq!(
        lines.len(),
        1,
        "one shard-mode render line in render.sbatch"
    );
    lines[0]
        .split_whitespace()
        .skip(3)
        .map(|w| w.trim_matches('"').to_string())
        .filter(|w| w != "$@")
        .collect()
}

#[test]
fn the_kubernetes_job_runs_the_command_the_slurm_self_test_runs() {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("farm/k8s/render-job.yaml"),
    )
    .unwrap();
    let docs = yaml::parse(&text).unwrap();
    let of_kind = |kind: &str| {
        let found: Vec<&yaml::Value> = docs
            .iter()
            .filter(|d| d.get("kind").str() == kind)
            .collect();
        assert_eq!(found.len(), 1, "one {kind}");
        found[0]
    };
    let job = of_kind("Job");
    assert_eq!(job.get("apiVersion").str(), "batch/v1");
    let spec = job.get("spec");
    assert_eq!(spec.get("completionMode").str(), "Indexed");
    let completions = spec.get("completions").int();
    assert!(completions >= 1 && spec.get("parallelism").int() >= 1);
    let pod = spec.path("template.spec");
    assert!(["OnFailure", "Never"].contains(&pod.get("restartPolicy").str()));
    let containers = pod.get("containers").seq();
    assert_eq!(containers.len(), 1);
    let c = &containers[0];
    let command: Vec<String> = c
        .get("command")
        .seq()
        .iter()
        .map(|w| w.str().to_string())
        .collect();
    let env: Vec<(String, String)> = c
        .get("env")
        .seq()
        .iter()
        .map(|e| {
            (
                e.get("name").str().to_string(),
                e.get("value").str().to_string(),
            )
        })
        .collect();
    // N is the Job's completions.
    let shards = env
        .iter()
        .find(|(k, _)| k == "SNOWFALL_SHARDS")
        .map(|(_, v)| v.clone());
    assert_eq!(
        shards,
        Some(completions.to_string()),
        "SNOWFALL_SHARDS = completions"
    );
    // The command is render.sbatch's: the same flags in the same order, CONFIG and
    // OUT aside.
    assert_eq!(&command[..2], ["snowfall", "render"]);
    let sbatch = sbatch_shard_command();
    assert_eq!(sbatch[..3], ["$CONFIG", "--out", "$OUT"]);
    let words = &command[2..];
    assert_eq!(words.len(), sbatch.len(), "{words:?} against {sbatch:?}");
    for (w, s) in words.iter().zip(&sbatch) {
        match s.as_str() {
            "$CONFIG" | "$OUT" => {}
            "$THREADS" => assert!(w.parse::<u32>().is_ok(), "--threads {w}"),
            _ => assert_eq!(w, s),
        }
    }
    assert!(
        words.windows(2).any(|w| w == ["--shard", "auto"])
            && words.contains(&"--resume".to_string())
    );
    // The output folder is on a volume of the ReadWriteMany claim that the manifest
    // makes.
    let out = &words[2];
    let mounts = c.get("volumeMounts").seq();
    let mount = mounts
        .iter()
        .find(|m| out.starts_with(&format!("{}/", m.get("mountPath").str())))
        .expect("--out on a mounted volume");
    let volume = pod
        .get("volumes")
        .seq()
        .iter()
        .find(|v| v.get("name").str() == mount.get("name").str())
        .expect("the mounted volume");
    let pvc = of_kind("PersistentVolumeClaim");
    assert_eq!(
        volume.path("persistentVolumeClaim.claimName").str(),
        pvc.path("metadata.name").str()
    );
    assert!(pvc
        .path("spec.accessModes")
        .seq()
        .iter()
        .any(|m| m.str() == "ReadWriteMany"));
    assert!(c
        .path("resources.requests.cpu")
        .str()
        .parse::<u32>()
        .is_ok());

    // And it renders: each index of the Job run as the pod would (its command, its
    // environment, JOB_COMPLETION_INDEX), all at once, on a small scene into one folder
    // gives the single-process frames.
    let dir = temp("k8s");
    let config = write_config(&dir, "s.toml", &scene_text(10, 64, 48));
    let reference = reference(&config, &dir);
    let folder = dir.join("shot");
    let children: Vec<Child> = (0..completions)
        .map(|index| {
            let mut words = words.to_vec();
            words[0] = config.to_string_lossy().into_owned();
            words[2] = folder.to_string_lossy().into_owned();
            let mut vars: Vec<(&str, String)> =
                env.iter().map(|(k, v)| (k.as_str(), v.clone())).collect();
            vars.push(("JOB_COMPLETION_INDEX", index.to_string()));
            bin()
                .arg("render")
                .args(&words)
                .env_remove("SLURM_ARRAY_TASK_ID")
                .envs(vars)
                .stdin(Stdio::null())
                .stdout(Stdio::null())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    for child in children {
        let o = child.wait_with_output().unwrap();
        assert!(o.status.success(), "{}", stderr(&o));
    }
    assert_same_as(&folder, &reference);
}

/// A small study for the farm: ten points over three methods and the geometry
/// renderer, with the LOD tables and the gamma fit that only the merge makes.
const FARM_STUDY: &str = r#"
[study]
name = "farm"
scene = "scene.toml"
frames = "0..3"
repeats = 1
[reference]
spp = 16
[sweep]
method = ["isotropic", "basic", "improved"]
orientations = [6, 24]
gamma = [1, 3]
geometry_spp = [1, 4]
[lod]
blend = [0, 1]
[gamma]
range = [0.2, 5]
"#;

/// `snowfall study STUDY --out OUT EXTRA...`, started.
fn spawn_study(study: &Path, out: &Path, extra: &[&str]) -> Child {
    bin()
        .arg("study")
        .arg(study)
        .arg("--out")
        .arg(out)
        .args(extra)
        .env_remove("SLURM_ARRAY_TASK_ID")
        .env_remove("JOB_COMPLETION_INDEX")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// Runs every `study` of `runs` at once; each must exit 0. Returns their stderr.
fn studies_at_once(study: &Path, out: &Path, runs: &[Vec<&str>]) -> Vec<String> {
    let children: Vec<Child> = runs.iter().map(|r| spawn_study(study, out, r)).collect();
    children
        .into_iter()
        .zip(runs)
        .map(|(c, r)| {
            let o = c.wait_with_output().unwrap();
            assert!(o.status.success(), "study {r:?}: {}", stderr(&o));
            stderr(&o)
        })
        .collect()
}

/// The points a study run measured, from its progress lines (`point LABEL (i/n) S s`).
fn points_measured(stderr: &str) -> Vec<String> {
    stderr
        .lines()
        .filter(|l| l.starts_with("point "))
        .map(|l| l["point ".len()..l.rfind(" (").unwrap()].to_string())
        .collect()
}

/// `points.csv` of `out` without the columns that depend on time (the times, and
/// the Pareto fronts they make) or on the thread count (the key), by label.
fn untimed_points(out: &Path) -> BTreeMap<String, Vec<(String, String)>> {
    let text = std::fs::read_to_string(out.join("points.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    let timed = [
        "key",
        "build_ms",
        "prepare_ms",
        "render_ms",
        "frame_ms",
        "front_time",
        "front_bytes",
    ];
    lines
        .map(|l| {
            let fields: Vec<&str> = l.split(',').collect();
            assert_eq!(fields.len(), header.len(), "{l}");
            let row: Vec<(String, String)> = header
                .iter()
                .zip(&fields)
                .filter(|(h, _)| !timed.contains(&h.as_str()))
                .map(|(h, f)| (h.clone(), f.to_string()))
                .collect();
            (fields[1].to_string(), row)
        })
        .collect()
}

/// Checks the merged study folder `out` against the one-process study `reference`:
/// the same points with the same errors, byte-identical images and heat maps, the
/// report, and nothing of the farm left (no per-point file, no claim, no temporary).
fn assert_same_study(out: &Path, reference: &Path) {
    assert_eq!(untimed_points(out), untimed_points(reference));
    for d in ["images", "heat"] {
        let (got, want) = (tree(&out.join(d)), tree(&reference.join(d)));
        assert_eq!(
            got.keys().collect::<Vec<_>>(),
            want.keys().collect::<Vec<_>>(),
            "{d}"
        );
        for (name, bytes) in want {
            assert!(got[&name] == bytes, "{d}/{name} differs");
        }
    }
    for f in ["report.md", "lod.csv", "gamma.csv"] {
        assert!(out.join(f).is_file(), "{f}");
    }
    assert!(
        !out.join("points").exists(),
        "the per-point files were merged"
    );
    assert!(!out.join(".claims").exists(), "no claim left");
    assert!(
        !tree(out).keys().any(|n| n.ends_with(".partial")),
        "no temporary file left"
    );
}

#[test]
fn a_study_on_a_farm_is_the_study_of_one_process() {
    let dir = temp("study");
    std::fs::write(dir.join("scene.toml"), common::TINY_STUDY_SCENE).unwrap();
    let study = write_config(&dir, "study.toml", FARM_STUDY);
    let reference = dir.join("reference");
    let o = spawn_study(&study, &reference, &[])
        .wait_with_output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let all = points_measured(&stderr(&o));
    assert_eq!(all.len(), 10);
    // The merge runs with the workers' --threads: a point's key holds the thread
    // count (its times depend on it), and one measured with another is measured again.
    let merge_with = |out: &Path, extra: &[&str]| {
        let o = spawn_study(&study, out, extra).wait_with_output().unwrap();
        assert!(o.status.success(), "{}", stderr(&o));
        stderr(&o)
    };
    let merge = |out: &Path| merge_with(out, &[]);

    // Three shards at once: each measures its points (by position in the study's
    // list), none of them the report; the merge measures nothing.
    let out = dir.join("shards");
    let logs = studies_at_once(
        &study,
        &out,
        &[
            vec!["--shard", "0/3"],
            vec!["--shard", "1/3"],
            vec!["--shard", "2/3"],
        ],
    );
    for (i, log) in logs.iter().enumerate() {
        let want: Vec<String> = all.iter().skip(i).step_by(3).cloned().collect();
        assert_eq!(points_measured(log), want, "shard {i}/3");
        assert!(log.contains("a farm worker's share"), "{log}");
    }
    assert!(!out.join("report.md").exists() && !out.join("points.csv").exists());
    assert_eq!(std::fs::read_dir(out.join("points")).unwrap().count(), 10);
    // A killed worker's temporary file is cleaned up by the merge.
    let mut dead = Command::new("true").spawn().unwrap();
    dead.wait().unwrap();
    let host = snowfall::film::host_name();
    std::fs::write(
        out.join(format!(".points.csv~{host}~{}~0.partial", dead.id())),
        "half a row",
    )
    .unwrap();
    let log = merge(&out);
    assert!(
        log.contains("study: 10 point(s) (0 measured now, 10 kept"),
        "{log}"
    );
    assert_same_study(&out, &reference);

    // Four claim workers at once: each point measured once, by one of them.
    let out = dir.join("claims");
    let logs = studies_at_once(&study, &out, &vec![vec!["--claim", "--threads", "1"]; 4]);
    let mut measured: Vec<String> = logs.iter().flat_map(|l| points_measured(l)).collect();
    measured.sort();
    let mut want = all.clone();
    want.sort();
    assert_eq!(measured, want, "each point measured by exactly one worker");
    let log = merge(&out);
    assert!(
        log.contains("(10 measured now, 0 kept"),
        "other threads, other keys: {log}"
    );
    let out = dir.join("claims-1");
    studies_at_once(&study, &out, &vec![vec!["--claim", "--threads", "1"]; 4]);
    let log = merge_with(&out, &["--threads", "1"]);
    assert!(log.contains("(0 measured now, 10 kept"), "{log}");
    assert_same_study(&out, &reference);

    // One shard of three ran: the merge measures the other two shards' points.
    let out = dir.join("partial");
    studies_at_once(&study, &out, &[vec!["--shard", "1/3"]]);
    let log = merge(&out);
    let mut rest = points_measured(&log);
    rest.sort();
    let mut want: Vec<String> = all
        .iter()
        .enumerate()
        .filter(|(i, _)| i % 3 != 1)
        .map(|(_, p)| p.clone())
        .collect();
    want.sort();
    assert_eq!(rest, want);
    assert_same_study(&out, &reference);

    // Bad farm flags: one line naming the flag, exit 2, nothing written.
    for (args, says) in [
        (vec!["--shard", "0/2", "--claim"], "--claim: "),
        (vec!["--shard", "0/2", "--fresh"], "--fresh: "),
        (vec!["--shard", "2/2"], "--shard: "),
        (vec!["--shard", "auto"], "--shard auto: "),
        (vec!["--claim", "--lease", "0"], "--lease: "),
    ] {
        let bad = dir.join("bad");
        let o = spawn_study(&study, &bad, &args).wait_with_output().unwrap();
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {e}");
        assert_eq!(e.lines().count(), 1, "{args:?}: {e}");
        assert!(
            e.starts_with("error: ") && e.contains(says),
            "{args:?}: {e}"
        );
        assert!(!bad.exists(), "{args:?}");
    }
}
