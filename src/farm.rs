//! Rendering on a farm: shards (`--shard I/N`, `--shard auto` from Slurm's or
//! Kubernetes' variables) and frame claims (`--claim`), for any number of workers
//! writing one output folder on a shared filesystem with NFS semantics (an atomic
//! rename and an O_EXCL create, no locks across machines).
//!
//! A claim is the file `DIR/.claims/NAME` (NAME a frame number, or a study point's
//! image name), made with O_EXCL. It holds its holder's host, process, start time and
//! lease:
//!
//! ```text
//! host = node-3
//! pid = 41235
//! started = 1765958400.125
//! lease = 120
//! token = node-3~41235~1765958400125000000~0
//! ```
//!
//! While the holder works, a thread of its own touches the file (its mtime) every
//! quarter of the lease. A claim is *expired* when its file was not touched for longer
//! than its lease (the holder was killed, or its machine lost), or at once when its
//! holder is a process of this host that no longer runs. An expired claim is taken
//! over: renamed to a name of the taker's own (of several takers, one wins the rename),
//! checked again, removed, and claimed anew with O_EXCL. The holder removes its claim
//! once the work is in place, unless another worker took it over meanwhile.

use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use crate::error::{Error, Result};
use crate::film::host_name;

/// A worker's share of a list: the items whose position in the list is `index`
/// modulo `count`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub index: u32,
    pub count: u32,
}

impl Shard {
    /// The items of `list` at the positions `index`, `index + count`, ...
    pub fn select<T: Copy>(&self, list: &[T]) -> Vec<T> {
        list.iter()
            .enumerate()
            .filter(|(i, _)| *i as u64 % self.count as u64 == self.index as u64)
            .map(|(_, &t)| t)
            .collect()
    }
}

/// `--shard` as written: fixed, or `auto` with an optional count.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ShardSpec {
    Fixed(Shard),
    Auto(Option<u32>),
}

/// Most shards `--shard` accepts.
pub const MAX_SHARDS: u32 = 1_000_000;

/// Parses `--shard`: `I/N` (0 <= I < N <= 1000000), `auto`, or `auto/N`.
pub fn parse_shard(text: &str) -> Result<ShardSpec> {
    let err = |why: &str| {
        Error::input(format!(
            "'{}' {why}; allowed: I/N with 0 <= I < N <= {MAX_SHARDS} (this worker's share: the frames at positions I, I+N, I+2N, ...), auto (I and N from SLURM_ARRAY_TASK_* or JOB_COMPLETION_INDEX with SNOWFALL_SHARDS), or auto/N",
            crate::error::clip(text)
        ))
        .at("--shard")
    };
    let count = |s: &str| {
        s.trim()
            .parse::<u32>()
            .ok()
            .filter(|n| (1..=MAX_SHARDS).contains(n))
            .ok_or_else(|| err("has no shard count N from 1 to 1000000"))
    };
    let t = text.trim();
    if t == "auto" {
        return Ok(ShardSpec::Auto(None));
    }
    let Some((a, b)) = t.split_once('/') else {
        return Err(err("is not a shard"));
    };
    if a.trim() == "auto" {
        return Ok(ShardSpec::Auto(Some(count(b)?)));
    }
    let n = count(b)?;
    let i = a
        .trim()
        .parse::<u32>()
        .map_err(|_| err("has no shard index I"))?;
    if i >= n {
        return Err(err("has I >= N (shards are numbered from 0)"));
    }
    Ok(ShardSpec::Fixed(Shard { index: i, count: n }))
}

/// The shard of `spec`, with `auto` read from the scheduler's variables through `env`:
///
/// - Slurm (`SLURM_ARRAY_TASK_ID` set): I = (ID - MIN) / STEP and N = (MAX - MIN) /
///   STEP + 1 from `SLURM_ARRAY_TASK_MIN`, `_MAX` and `_STEP` (1 when unset), or N =
///   `SLURM_ARRAY_TASK_COUNT`; when both give N they must agree (an array of a list
///   of ids, `--array=1,4,9`, has no position to take: use a range);
/// - Kubernetes (`JOB_COMPLETION_INDEX` set): I is it, N is `auto/N`'s or
///   `SNOWFALL_SHARDS`.
///
/// `auto/N` must agree with the scheduler's N. A missing or inconsistent variable is
/// an input error naming it.
pub fn resolve_shard(spec: ShardSpec, env: &dyn Fn(&str) -> Option<String>) -> Result<Shard> {
    let given = match spec {
        ShardSpec::Fixed(s) => return Ok(s),
        ShardSpec::Auto(n) => n,
    };
    let fail = |msg: String| Error::input(msg).at("--shard auto");
    let number = |name: &str| -> Result<Option<u64>> {
        match env(name) {
            None => Ok(None),
            Some(v) if v.trim().is_empty() => Ok(None),
            Some(v) => v.trim().parse::<u64>().map(Some).map_err(|_| {
                fail(format!(
                    "{name}={v:?} is not a whole number; allowed: the index the scheduler sets"
                ))
            }),
        }
    };
    let shard = if let Some(id) = number("SLURM_ARRAY_TASK_ID")? {
        let Some(min) = number("SLURM_ARRAY_TASK_MIN")? else {
            return Err(fail(format!(
                "SLURM_ARRAY_TASK_ID={id} but SLURM_ARRAY_TASK_MIN is not set; allowed: the variables of a Slurm job array (sbatch --array=A-B)"
            )));
        };
        let step = number("SLURM_ARRAY_TASK_STEP")?.unwrap_or(1);
        if step == 0 {
            return Err(fail(
                "SLURM_ARRAY_TASK_STEP=0; allowed: a step of 1 or more".into(),
            ));
        }
        let max = number("SLURM_ARRAY_TASK_MAX")?;
        let count = number("SLURM_ARRAY_TASK_COUNT")?;
        let from_max = match max {
            Some(max) if max < min => {
                return Err(fail(format!(
                    "SLURM_ARRAY_TASK_MAX={max} is below SLURM_ARRAY_TASK_MIN={min}"
                )))
            }
            Some(max) => Some((max - min) / step + 1),
            None => None,
        };
        let n = match (from_max, count) {
            (Some(a), Some(b)) if a != b => {
                return Err(fail(format!(
                    "SLURM_ARRAY_TASK_COUNT={b} but MIN={min}, MAX={}, STEP={step} make {a} tasks; allowed: an array of a range of ids (--array=0-{}), not a list",
                    max.unwrap_or(0),
                    b.saturating_sub(1)
                )))
            }
            (Some(a), _) | (None, Some(a)) => a,
            (None, None) => {
                return Err(fail(format!(
                    "SLURM_ARRAY_TASK_ID={id} but neither SLURM_ARRAY_TASK_MAX nor SLURM_ARRAY_TASK_COUNT is set"
                )))
            }
        };
        if id < min || (id - min) % step != 0 || (id - min) / step >= n {
            return Err(fail(format!(
                "SLURM_ARRAY_TASK_ID={id} is not one of the array's {n} ids from SLURM_ARRAY_TASK_MIN={min} by SLURM_ARRAY_TASK_STEP={step}"
            )));
        }
        let i = (id - min) / step;
        if n > MAX_SHARDS as u64 {
            return Err(fail(format!(
                "the Slurm array has {n} tasks; allowed: at most {MAX_SHARDS}"
            )));
        }
        Shard {
            index: i as u32,
            count: n as u32,
        }
    } else if let Some(i) = number("JOB_COMPLETION_INDEX")? {
        let from_env = number("SNOWFALL_SHARDS")?;
        let n = match (given, from_env) {
            (Some(a), Some(b)) if a as u64 != b => {
                return Err(fail(format!(
                    "--shard auto/{a} but SNOWFALL_SHARDS={b}; allowed: the same count, or one of them"
                )))
            }
            (Some(a), _) => a as u64,
            (None, Some(b)) => b,
            (None, None) => {
                return Err(fail(format!(
                    "JOB_COMPLETION_INDEX={i} but no shard count: allowed: --shard auto/N, or SNOWFALL_SHARDS=N set to the Job's completions"
                )))
            }
        };
        if n == 0 || n > MAX_SHARDS as u64 {
            return Err(fail(format!(
                "{n} shards; allowed: 1 to {MAX_SHARDS} (SNOWFALL_SHARDS)"
            )));
        }
        if i >= n {
            return Err(fail(format!(
                "JOB_COMPLETION_INDEX={i} is not below the shard count {n}"
            )));
        }
        Shard {
            index: i as u32,
            count: n as u32,
        }
    } else {
        return Err(fail(
            "neither SLURM_ARRAY_TASK_ID (a Slurm job array) nor JOB_COMPLETION_INDEX (a Kubernetes Indexed Job) is set; allowed: run under one of them, or --shard I/N".into(),
        ));
    };
    if let Some(n) = given {
        if n != shard.count {
            return Err(fail(format!(
                "--shard auto/{n} but the scheduler runs {} tasks; allowed: the same count, or auto alone",
                shard.count
            )));
        }
    }
    Ok(shard)
}

/// Whether process `pid` runs on this host: its `/proc` entry exists and is not a
/// zombie. Where there is no `/proc` (not Linux), every process counts as running,
/// and only the lease ends a claim.
pub fn process_runs(pid: u32) -> bool {
    if !Path::new("/proc/self").exists() {
        return true;
    }
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Ok(stat) => {
            // The state follows the command's closing parenthesis.
            let state = stat
                .rsplit_once(')')
                .and_then(|(_, r)| r.trim().chars().next());
            !matches!(state, Some('Z') | Some('X'))
        }
        Err(_) => false,
    }
}

/// The default lease of a claim: a claim not touched for this long is taken over.
pub const DEFAULT_LEASE: Duration = Duration::from_secs(120);

/// Seconds since the Unix epoch.
fn unix_now() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// What a claim file says.
#[derive(Debug, Clone, PartialEq)]
pub struct ClaimInfo {
    pub host: String,
    pub pid: u32,
    /// When the claim was made, seconds since the Unix epoch.
    pub started: f64,
    /// Its lease, seconds.
    pub lease: f64,
    pub token: String,
}

impl ClaimInfo {
    fn to_text(&self) -> String {
        format!(
            "host = {}\npid = {}\nstarted = {:.3}\nlease = {}\ntoken = {}\n",
            self.host, self.pid, self.started, self.lease, self.token
        )
    }

    fn parse(text: &str) -> Option<ClaimInfo> {
        let (mut host, mut pid, mut started, mut lease, mut token) = (None, None, None, None, None);
        for line in text.lines() {
            let (k, v) = line.split_once(" = ")?;
            match k {
                "host" => host = Some(v.to_string()),
                "pid" => pid = v.parse().ok(),
                "started" => started = v.parse().ok(),
                "lease" => lease = v.parse().ok(),
                "token" => token = Some(v.to_string()),
                _ => {}
            }
        }
        Some(ClaimInfo {
            host: host?,
            pid: pid?,
            started: started?,
            lease: lease?,
            token: token?,
        })
    }
}

/// A claim file as found: what it says (`None` while its holder is still writing it)
/// and how long ago it was last touched.
#[derive(Debug, Clone)]
pub struct ClaimState {
    pub name: String,
    pub info: Option<ClaimInfo>,
    /// Seconds since the file was last touched (its mtime).
    pub idle: f64,
    pub expired: bool,
}

/// Largest claim file read (a claim is a few lines).
const MAX_CLAIM_BYTES: u64 = 64 << 10;

/// Reads the claim at `path`; `None` if there is none. `lease` stands for the lease
/// of a claim whose holder has not written it yet.
pub fn read_claim(path: &Path, lease: Duration) -> Option<ClaimState> {
    let meta = std::fs::metadata(path).ok()?;
    let bytes = crate::files::read_capped(path, MAX_CLAIM_BYTES).unwrap_or_default();
    let info = ClaimInfo::parse(&String::from_utf8_lossy(&bytes));
    let idle = meta
        .modified()
        .ok()
        .and_then(|m| SystemTime::now().duration_since(m).ok())
        .map_or(0.0, |d| d.as_secs_f64());
    let lease = info.as_ref().map_or(lease.as_secs_f64(), |i| i.lease);
    let dead_here = info
        .as_ref()
        .is_some_and(|i| i.host == host_name() && !process_runs(i.pid));
    Some(ClaimState {
        name: path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default(),
        info,
        idle,
        expired: dead_here || idle > lease,
    })
}

/// The claims in `dir` (the output folder), by name.
pub fn list_claims(dir: &Path) -> Vec<ClaimState> {
    let folder = dir.join(CLAIMS);
    let Ok(entries) = std::fs::read_dir(&folder) else {
        return Vec::new();
    };
    let mut claims: Vec<ClaimState> = entries
        .flatten()
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            if name.starts_with('.') {
                return None;
            }
            read_claim(&e.path(), DEFAULT_LEASE)
        })
        .collect();
    claims.sort_by(|a, b| a.name.cmp(&b.name));
    claims
}

/// The claims folder's name inside the output folder.
pub const CLAIMS: &str = ".claims";

/// The claims of one output folder, as one worker makes them.
#[derive(Debug, Clone)]
pub struct Claims {
    folder: PathBuf,
    lease: Duration,
}

/// A claim this worker holds; dropping it stops its heartbeat and removes the file
/// (unless another worker took it over).
#[derive(Debug)]
pub struct Claim {
    path: PathBuf,
    token: String,
    stop: Option<mpsc::Sender<()>>,
    heartbeat: Option<std::thread::JoinHandle<()>>,
}

impl Drop for Claim {
    fn drop(&mut self) {
        drop(self.stop.take());
        if let Some(h) = self.heartbeat.take() {
            let _ = h.join();
        }
        let ours = std::fs::read_to_string(&self.path)
            .ok()
            .and_then(|t| ClaimInfo::parse(&t))
            .is_some_and(|i| i.token == self.token);
        if ours {
            let _ = std::fs::remove_file(&self.path);
        }
    }
}

impl Claims {
    /// The claims of the output folder `dir` with this worker's `lease` (made if
    /// missing).
    pub fn new(dir: &Path, lease: Duration) -> Result<Claims> {
        let folder = dir.join(CLAIMS);
        std::fs::create_dir_all(&folder).map_err(|e| Error::io(&folder, &e))?;
        Ok(Claims { folder, lease })
    }

    /// The lease of this worker's claims.
    pub fn lease(&self) -> Duration {
        self.lease
    }

    /// How long a worker waits before looking again at work other workers hold: an
    /// eighth of the lease, from 50 ms to 1 s.
    pub fn poll(&self) -> Duration {
        (self.lease / 8).clamp(Duration::from_millis(50), Duration::from_secs(1))
    }

    /// Claims `name`: made with O_EXCL, or taken over when the claim there expired.
    /// `None` when another worker holds it.
    pub fn try_claim(&self, name: &str) -> Result<Option<Claim>> {
        static SEQ: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
        let path = self.folder.join(name);
        for _ in 0..4 {
            let seq = SEQ.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            match std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(&path)
            {
                Ok(mut file) => {
                    use std::io::Write;
                    let started = unix_now();
                    let info = ClaimInfo {
                        host: host_name().to_string(),
                        pid: std::process::id(),
                        started,
                        lease: self.lease.as_secs_f64(),
                        token: format!(
                            "{}~{}~{}~{seq}",
                            host_name(),
                            std::process::id(),
                            (started * 1e9) as u128
                        ),
                    };
                    file.write_all(info.to_text().as_bytes())
                        .and_then(|_| file.sync_all())
                        .map_err(|e| Error::io(&path, &e))?;
                    drop(file);
                    return Ok(Some(self.hold(path, info.token)));
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    let Some(state) = read_claim(&path, self.lease) else {
                        continue; // released meanwhile: claim it
                    };
                    if !state.expired {
                        return Ok(None);
                    }
                    // Take it over: of several takers, one wins the rename.
                    let private = self.folder.join(format!(
                        ".{name}~{}~{}~{seq}.expired",
                        host_name(),
                        std::process::id()
                    ));
                    match std::fs::rename(&path, &private) {
                        Ok(()) => {}
                        Err(e) if e.kind() == std::io::ErrorKind::NotFound => continue,
                        Err(e) => return Err(Error::io(&path, &e)),
                    }
                    let still_expired = read_claim(&private, self.lease).is_none_or(|s| s.expired);
                    if !still_expired {
                        // A fresh claim made since we looked: put it back unless
                        // someone claimed the name meanwhile.
                        let _ = std::fs::hard_link(&private, &path);
                        let _ = std::fs::remove_file(&private);
                        return Ok(None);
                    }
                    let _ = std::fs::remove_file(&private);
                }
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                    // The last worker of an earlier round removed the empty folder.
                    std::fs::create_dir_all(&self.folder)
                        .map_err(|e| Error::io(&self.folder, &e))?;
                }
                Err(e) => return Err(Error::io(&path, &e)),
            }
        }
        Ok(None)
    }

    /// Removes the claims folder if it is empty (the last worker out tidies up).
    pub fn tidy(&self) {
        let _ = std::fs::remove_dir(&self.folder);
    }

    /// Starts the heartbeat of the claim at `path`.
    fn hold(&self, path: PathBuf, token: String) -> Claim {
        let (stop, wait) = mpsc::channel::<()>();
        let beat = (self.lease / 4).max(Duration::from_millis(50));
        let file = path.clone();
        let heartbeat = std::thread::Builder::new()
            .name("claim heartbeat".into())
            .spawn(move || {
                while let Err(mpsc::RecvTimeoutError::Timeout) = wait.recv_timeout(beat) {
                    let touched = std::fs::OpenOptions::new()
                        .write(true)
                        .open(&file)
                        .and_then(|f| f.set_modified(SystemTime::now()));
                    if touched.is_err() {
                        break;
                    }
                }
            })
            .ok();
        Claim {
            path,
            token,
            stop: Some(stop),
            heartbeat,
        }
    }
}

/// Parses `--lease SECONDS` (1 to 86400).
pub fn parse_lease(text: &str) -> Result<Duration> {
    text.trim()
        .parse::<f64>()
        .ok()
        .filter(|s| (1.0..=86400.0).contains(s))
        .map(Duration::from_secs_f64)
        .ok_or_else(|| {
            Error::input(format!(
                "'{}'; allowed: seconds from 1 to 86400 (a claim not touched for this long is taken over; its holder touches it every quarter of it)",
                crate::error::clip(text)
            ))
            .at("--lease")
        })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    fn env(vars: &[(&str, &str)]) -> impl Fn(&str) -> Option<String> {
        let map: HashMap<String, String> = vars
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        move |k| map.get(k).cloned()
    }

    #[test]
    fn shards_parse_and_select_by_position() {
        let s = parse_shard("1/3").unwrap();
        assert_eq!(s, ShardSpec::Fixed(Shard { index: 1, count: 3 }));
        let ShardSpec::Fixed(s) = s else { panic!() };
        assert_eq!(s.select(&[10, 11, 12, 13, 14, 15, 16]), vec![11, 14]);
        assert_eq!(parse_shard("auto").unwrap(), ShardSpec::Auto(None));
        assert_eq!(parse_shard("auto/8").unwrap(), ShardSpec::Auto(Some(8)));
        for bad in [
            "3/3", "1", "a/2", "1/0", "-1/2", "auto/0", "auto/x", "", "1/2/3",
        ] {
            let e = parse_shard(bad).unwrap_err();
            assert_eq!(e.exit_code(), 2);
            assert!(e.to_string().starts_with("--shard: "), "{e}");
        }
    }

    #[test]
    fn auto_shards_come_from_slurm_or_kubernetes() {
        let auto = ShardSpec::Auto(None);
        let slurm = |id: &str| {
            env(&[
                ("SLURM_ARRAY_TASK_ID", id),
                ("SLURM_ARRAY_TASK_MIN", "10"),
                ("SLURM_ARRAY_TASK_MAX", "16"),
                ("SLURM_ARRAY_TASK_STEP", "2"),
                ("SLURM_ARRAY_TASK_COUNT", "4"),
            ])
        };
        assert_eq!(
            resolve_shard(auto, &slurm("14")).unwrap(),
            Shard { index: 2, count: 4 }
        );
        assert_eq!(
            resolve_shard(ShardSpec::Auto(Some(4)), &slurm("10")).unwrap(),
            Shard { index: 0, count: 4 }
        );
        let no_step = env(&[
            ("SLURM_ARRAY_TASK_ID", "3"),
            ("SLURM_ARRAY_TASK_MIN", "0"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
        ]);
        assert_eq!(
            resolve_shard(auto, &no_step).unwrap(),
            Shard { index: 3, count: 4 }
        );
        let k8s = env(&[("JOB_COMPLETION_INDEX", "5"), ("SNOWFALL_SHARDS", "8")]);
        assert_eq!(
            resolve_shard(auto, &k8s).unwrap(),
            Shard { index: 5, count: 8 }
        );
        let k8s_flag = env(&[("JOB_COMPLETION_INDEX", "5")]);
        assert_eq!(
            resolve_shard(ShardSpec::Auto(Some(6)), &k8s_flag).unwrap(),
            Shard { index: 5, count: 6 }
        );
        type Env = Box<dyn Fn(&str) -> Option<String>>;
        let bad: Vec<(ShardSpec, Env, &str)> = vec![
            (auto, Box::new(env(&[])), "neither SLURM_ARRAY_TASK_ID"),
            (
                auto,
                Box::new(slurm("13")),
                "SLURM_ARRAY_TASK_ID=13 is not one",
            ),
            (
                auto,
                Box::new(slurm("18")),
                "SLURM_ARRAY_TASK_ID=18 is not one",
            ),
            (auto, Box::new(slurm("x")), "SLURM_ARRAY_TASK_ID=\"x\""),
            (ShardSpec::Auto(Some(3)), Box::new(slurm("10")), "auto/3"),
            (
                auto,
                Box::new(env(&[
                    ("SLURM_ARRAY_TASK_ID", "1"),
                    ("SLURM_ARRAY_TASK_MIN", "1"),
                    ("SLURM_ARRAY_TASK_MAX", "9"),
                    ("SLURM_ARRAY_TASK_COUNT", "3"),
                ])),
                "SLURM_ARRAY_TASK_COUNT=3",
            ),
            (
                auto,
                Box::new(env(&[("SLURM_ARRAY_TASK_ID", "1")])),
                "SLURM_ARRAY_TASK_MIN is not set",
            ),
            (
                auto,
                Box::new(env(&[
                    ("SLURM_ARRAY_TASK_ID", "1"),
                    ("SLURM_ARRAY_TASK_MIN", "0"),
                ])),
                "neither SLURM_ARRAY_TASK_MAX nor",
            ),
            (auto, Box::new(k8s_flag), "no shard count"),
            (
                auto,
                Box::new(env(&[
                    ("JOB_COMPLETION_INDEX", "8"),
                    ("SNOWFALL_SHARDS", "8"),
                ])),
                "not below",
            ),
            (
                ShardSpec::Auto(Some(4)),
                Box::new(env(&[
                    ("JOB_COMPLETION_INDEX", "1"),
                    ("SNOWFALL_SHARDS", "8"),
                ])),
                "SNOWFALL_SHARDS=8",
            ),
        ];
        for (spec, vars, says) in bad {
            let e = resolve_shard(spec, &*vars).unwrap_err();
            assert_eq!(e.exit_code(), 2);
            let m = e.to_string();
            assert!(m.starts_with("--shard auto: ") && m.contains(says), "{m}");
        }
    }

    #[test]
    fn a_claim_is_exclusive_and_released() {
        let dir = std::env::temp_dir().join(format!("snowfall-claims-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let claims = Claims::new(&dir, Duration::from_secs(60)).unwrap();
        let a = claims.try_claim("0007").unwrap().expect("free");
        assert!(claims.try_claim("0007").unwrap().is_none(), "held");
        let listed = list_claims(&dir);
        assert_eq!(listed.len(), 1);
        let info = listed[0].info.clone().unwrap();
        assert_eq!(
            (info.pid, info.host.as_str()),
            (std::process::id(), host_name())
        );
        assert!(!listed[0].expired);
        drop(a);
        assert!(list_claims(&dir).is_empty());
        // A claim of a process of this host that no longer runs is taken over at once.
        let path = dir.join(CLAIMS).join("0008");
        let dead = ClaimInfo {
            host: host_name().to_string(),
            pid: u32::MAX - 1,
            started: unix_now(),
            lease: 3600.0,
            token: "t".into(),
        };
        std::fs::write(&path, dead.to_text()).unwrap();
        assert!(read_claim(&path, DEFAULT_LEASE).unwrap().expired);
        let b = claims.try_claim("0008").unwrap().expect("taken over");
        // Another host's claim, touched now, is held; untouched for longer than its
        // lease, it is taken over.
        drop(b);
        let other = ClaimInfo {
            host: "elsewhere".into(),
            lease: 30.0,
            ..dead
        };
        std::fs::write(&path, other.to_text()).unwrap();
        assert!(claims.try_claim("0008").unwrap().is_none());
        let old = SystemTime::now() - Duration::from_secs(31);
        std::fs::File::options()
            .write(true)
            .open(&path)
            .unwrap()
            .set_modified(old)
            .unwrap();
        let c = claims.try_claim("0008").unwrap().expect("lease ran out");
        drop(c);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
