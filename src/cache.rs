//! The multi-resolution texture cache: textures keyed by (prototype, level) for the
//! scene's method, built on first use, shared by every instance and frame. A level that
//! no flake needs is never built. For the isotropic method a prototype's finest-grid
//! voxelization (sparse: only voxels holding geometry) is made once, the first time any
//! of its levels is needed, and every level is the block mean of it; the anisotropic
//! methods cut each level straight from the polygons (docs/method.md §6), the
//! basic type on a direction set per orientation count, made once and shared. Every
//! build is recorded (what, bytes, time) for the run summary.

use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};
use std::time::{Duration, Instant};

use rayon::prelude::*;

use crate::config::{Calibration as CalibrationMode, Method, ShadingDesc, TextureDesc};
use crate::flake::Prototype;
use crate::texture::basic::{BasicLevel, SphereDirs};
use crate::texture::calibrate::{self, Calibration};
use crate::texture::improved::ImprovedLevel;
use crate::texture::sky::SkyTable;
use crate::texture::{voxelize_with, GridFrame, Texture, Voxelization};

/// One built level of a prototype: its texture and the tables made with it.
#[derive(Debug, Clone)]
pub struct Level {
    pub texture: Arc<Texture>,
    /// Its calibration (coarse levels with `texture.calibration` on).
    pub calibration: Option<Arc<Calibration>>,
    /// Its sky visibility table ([`TextureCache::with_sky`]).
    pub sky: Option<Arc<SkyTable>>,
}

/// One texture the cache built.
#[derive(Debug, Clone, PartialEq)]
pub struct BuildRecord {
    pub prototype: u32,
    pub method: Method,
    pub level: u32,
    /// Voxels per edge of the level (without its empty halo).
    pub resolution: u32,
    /// See [`Texture::orientations`].
    pub orientations: u32,
    pub bytes: usize,
    /// Time to build this level from the voxelization.
    pub time: Duration,
}

pub struct TextureCache {
    method: Method,
    texture: TextureDesc,
    shading: ShadingDesc,
    prototypes: Arc<Vec<Prototype>>,
    frames: Vec<GridFrame>,
    voxelizations: Vec<OnceLock<Arc<Voxelization>>>,
    /// Every built level, with its tables.
    levels: Mutex<HashMap<(u32, u32), Level>>,
    /// The basic type's direction sets by orientation count, with their build time.
    directions: Mutex<HashMap<u32, (Arc<SphereDirs>, Duration)>>,
    records: Mutex<Vec<BuildRecord>>,
    /// `texture.calibration = "coverage"`: what each prototype's finest level absorbs
    /// along the calibration's directions, and its mean self-transmittances (the level built for it if no frame uses
    /// it, and dropped after).
    targets: Vec<OnceLock<Arc<calibrate::Targets>>>,
    /// Time spent calibrating: the finest levels' targets and every coarse level.
    calibration_time: Mutex<Duration>,
    /// Whether every built level gets its sky visibility table (`[light]
    /// ambient_occlusion` with the volume renderer).
    sky: bool,
    /// Time spent building the sky visibility tables.
    sky_time: Mutex<Duration>,
}

impl TextureCache {
    /// A cache for `texture.method` at `texture.resolution`; `shading` resolves the
    /// materials of the anisotropic methods.
    pub fn new(
        prototypes: Arc<Vec<Prototype>>,
        texture: &TextureDesc,
        shading: &ShadingDesc,
    ) -> Self {
        let frames = prototypes
            .iter()
            .map(|p| GridFrame::for_mesh(&p.mesh, texture.resolution))
            .collect();
        let voxelizations = prototypes.iter().map(|_| OnceLock::new()).collect();
        let targets = prototypes.iter().map(|_| OnceLock::new()).collect();
        TextureCache {
            method: texture.method,
            texture: texture.clone(),
            shading: shading.clone(),
            prototypes,
            frames,
            voxelizations,
            levels: Mutex::new(HashMap::new()),
            directions: Mutex::new(HashMap::new()),
            records: Mutex::new(Vec::new()),
            targets,
            calibration_time: Mutex::new(Duration::ZERO),
            sky: false,
            sky_time: Mutex::new(Duration::ZERO),
        }
    }

    /// This cache, building a sky visibility table ([`SkyTable`]) for every level
    /// it builds when `on`.
    pub fn with_sky(mut self, on: bool) -> Self {
        self.sky = on;
        self
    }

    /// The direction set of `n` orientations, made on first use.
    fn directions(&self, n: u32) -> Arc<SphereDirs> {
        let lock = || self.directions.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(d) = lock().get(&n) {
            return d.0.clone();
        }
        // Built outside the lock so that different counts build in parallel; the set
        // is deterministic, so a rare double build gives the same set.
        let start = Instant::now();
        let made = Arc::new(SphereDirs::new(n as usize));
        let time = start.elapsed();
        lock().entry(n).or_insert((made, time)).0.clone()
    }

    /// Builds one level (not cached).
    fn build(&self, p: u32, level: u32) -> Texture {
        let proto = &self.prototypes[p as usize];
        let frame = self.frames[p as usize];
        match self.method {
            Method::Isotropic => Texture::Isotropic(crate::texture::isotropic::IsoLevel::build(
                self.voxelization(p),
                level,
            )),
            Method::Basic => {
                let dirs = self.directions(self.texture.orientations_at(level));
                Texture::Basic(BasicLevel::build(
                    proto,
                    frame,
                    level,
                    dirs,
                    &self.texture,
                    &self.shading,
                ))
            }
            Method::Improved => Texture::Improved(ImprovedLevel::build(
                proto,
                frame,
                level,
                &self.texture,
                &self.shading,
            )),
        }
    }

    pub fn method(&self) -> Method {
        self.method
    }

    /// Where prototype `p`'s texture sits in flake space (known without building).
    pub fn frame(&self, p: u32) -> GridFrame {
        self.frames[p as usize]
    }

    fn voxelization(&self, p: u32) -> &Arc<Voxelization> {
        self.voxelizations[p as usize].get_or_init(|| {
            let proto = &self.prototypes[p as usize];
            Arc::new(voxelize_with(
                &proto.mesh,
                &proto.materials,
                self.frames[p as usize],
            ))
        })
    }

    /// Builds every key of `needed` (prototype, level) that is not cached yet, in
    /// parallel. The result does not depend on the order or the thread count.
    pub fn ensure(&self, needed: &[(u32, u32)]) {
        let mut missing: Vec<(u32, u32)> = {
            let levels = self.levels.lock().unwrap_or_else(|e| e.into_inner());
            needed
                .iter()
                .copied()
                .filter(|k| !levels.contains_key(k))
                .collect()
        };
        missing.sort_unstable();
        missing.dedup();
        if missing.is_empty() {
            return;
        }
        if self.method == Method::Basic {
            // Make the direction sets first, each once, in parallel.
            let mut counts: Vec<u32> = missing
                .iter()
                .map(|&(_, l)| self.texture.orientations_at(l))
                .collect();
            counts.sort_unstable();
            counts.dedup();
            counts.par_iter().for_each(|&n| {
                self.directions(n);
            });
        }
        if self.method == Method::Isotropic {
            // Each prototype's voxelization first, one task per prototype: it builds
            // in parallel itself inside its OnceLock, and a thread that waits in it
            // must not steal another level's task of the same prototype and wait on
            // the same lock again (a deadlock: seen with 8 threads).
            let mut protos: Vec<u32> = missing.iter().map(|k| k.0).collect();
            protos.dedup();
            protos.par_iter().for_each(|&p| {
                self.voxelization(p);
            });
        }
        let built: Vec<((u32, u32), Arc<Texture>, BuildRecord)> = missing
            .par_iter()
            .map(|&(p, level)| {
                let start = Instant::now();
                let tex = self.build(p, level).into_storage(self.texture.storage);
                let record = BuildRecord {
                    prototype: p,
                    method: self.method,
                    level,
                    orientations: tex.orientations(),
                    resolution: tex.resolution() - 2 * tex.halo(),
                    bytes: tex.bytes(),
                    time: start.elapsed(),
                };
                ((p, level), Arc::new(tex), record)
            })
            .collect();
        let calibrated: Vec<((u32, u32), Arc<Calibration>)> = if self.texture.calibration
            != CalibrationMode::None
        {
            let start = Instant::now();
            let fine = |p: u32| built.iter().find(|b| b.0 == (p, 0)).map(|b| b.1.clone());
            let mut protos: Vec<u32> = missing.iter().filter(|k| k.1 > 0).map(|k| k.0).collect();
            protos.dedup();
            protos.par_iter().for_each(|&p| {
                self.targets(p, fine(p));
            });
            let out = built
                .par_iter()
                .filter(|b| b.0 .1 > 0)
                .map(|((p, level), tex, _)| {
                    let targets = self.targets(*p, None);
                    let fine_per_voxel = (1u64 << level) as f32;
                    let c = calibrate::calibrate(tex, fine_per_voxel, &self.shading, &targets);
                    ((*p, *level), Arc::new(c))
                })
                .collect();
            *self
                .calibration_time
                .lock()
                .unwrap_or_else(|e| e.into_inner()) += start.elapsed();
            out
        } else {
            Vec::new()
        };
        let calibration_of =
            |key: (u32, u32)| calibrated.iter().find(|c| c.0 == key).map(|c| c.1.clone());
        let skies: Vec<Option<Arc<SkyTable>>> = if self.sky {
            let start = Instant::now();
            let skies = built
                .par_iter()
                .map(|(key, tex, _)| {
                    let c = calibration_of(*key);
                    let fine_per_voxel = (1u64 << key.1) as f32;
                    let table =
                        SkyTable::build(tex, fine_per_voxel, self.shading.gamma, c.as_deref());
                    Some(Arc::new(table))
                })
                .collect();
            *self.sky_time.lock().unwrap_or_else(|e| e.into_inner()) += start.elapsed();
            skies
        } else {
            vec![None; built.len()]
        };
        let mut levels = self.levels.lock().unwrap_or_else(|e| e.into_inner());
        let mut records = self.records.lock().unwrap_or_else(|e| e.into_inner());
        for ((key, texture, record), sky) in built.into_iter().zip(skies) {
            let calibration = calibration_of(key);
            levels.insert(
                key,
                Level {
                    texture,
                    calibration,
                    sky,
                },
            );
            records.push(record);
        }
    }

    /// What prototype `p`'s finest level absorbs along the calibration's directions,
    /// computed on first use from `fine` (just built) or the cached finest level, or
    /// from one built for it and dropped.
    fn targets(&self, p: u32, fine: Option<Arc<Texture>>) -> Arc<calibrate::Targets> {
        self.targets[p as usize]
            .get_or_init(|| {
                let cached = || {
                    self.levels
                        .lock()
                        .unwrap_or_else(|e| e.into_inner())
                        .get(&(p, 0))
                        .map(|l| l.texture.clone())
                };
                let fine = fine
                    .or_else(cached)
                    .unwrap_or_else(|| Arc::new(self.build(p, 0)));
                Arc::new(if self.texture.calibration == CalibrationMode::Emission {
                    calibrate::emission_targets(&fine, &self.shading, self.texture.step)
                } else {
                    calibrate::targets(
                        &fine,
                        self.shading.gamma,
                        &self.shading,
                        self.texture.calibration == CalibrationMode::Shadow,
                    )
                })
            })
            .clone()
    }

    /// The sky visibility tables built so far: (count, bytes, time).
    pub fn sky_record(&self) -> (usize, usize, Duration) {
        let levels = self.levels.lock().unwrap_or_else(|e| e.into_inner());
        let skies: Vec<&SkyTable> = levels.values().filter_map(|l| l.sky.as_deref()).collect();
        let bytes = skies.iter().map(|t| t.bytes()).sum();
        let time = *self.sky_time.lock().unwrap_or_else(|e| e.into_inner());
        (skies.len(), bytes, time)
    }

    /// Time spent calibrating coarse levels so far.
    pub fn calibration_time(&self) -> Duration {
        *self
            .calibration_time
            .lock()
            .unwrap_or_else(|e| e.into_inner())
    }

    /// The texture of (prototype, level), building it if needed.
    pub fn get(&self, p: u32, level: u32) -> Arc<Texture> {
        self.level(p, level).texture
    }

    /// Level `level` of prototype `p` with its tables, building it if needed: one
    /// lookup per instance and frame.
    pub fn level(&self, p: u32, level: u32) -> Level {
        loop {
            if let Some(l) = self
                .levels
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .get(&(p, level))
            {
                return l.clone();
            }
            self.ensure(&[(p, level)]);
        }
    }

    /// What was built so far, sorted by (prototype, level).
    pub fn records(&self) -> Vec<BuildRecord> {
        let mut r = self
            .records
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clone();
        r.sort_by_key(|r| (r.prototype, r.level));
        r
    }

    /// Voxelizations made so far: (prototype, sparse voxel count, bytes, time).
    pub fn voxelization_records(&self) -> Vec<(u32, usize, usize, Duration)> {
        self.voxelizations
            .iter()
            .enumerate()
            .filter_map(|(i, v)| {
                v.get()
                    .map(|v| (i as u32, v.voxels.len(), v.bytes(), v.build_time))
            })
            .collect()
    }

    /// The direction sets made so far: (orientation count, set, build time), by count.
    pub fn direction_records(&self) -> Vec<(u32, Arc<SphereDirs>, Duration)> {
        let d = self.directions.lock().unwrap_or_else(|e| e.into_inner());
        let mut r: Vec<_> = d.iter().map(|(&n, (s, t))| (n, s.clone(), *t)).collect();
        r.sort_by_key(|x| x.0);
        r
    }

    /// Bytes held by all built levels.
    pub fn bytes(&self) -> usize {
        self.levels
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .values()
            .map(|l| l.texture.bytes())
            .sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::flake::generate_prototypes;
    use std::path::Path;

    #[test]
    fn builds_only_what_is_asked_once_and_shares_it() {
        let desc =
            crate::config::parse("[snow]\nprototypes = 3", Path::new("t.toml")).expect("valid");
        let protos = Arc::new(generate_prototypes(&desc.snow, desc.seed));
        let mut texture = desc.texture.clone();
        texture.resolution = 32;
        texture.method = Method::Isotropic;
        let cache = TextureCache::new(protos, &texture, &desc.shading);
        assert!(cache.records().is_empty() && cache.voxelization_records().is_empty());
        cache.ensure(&[(1, 2), (1, 2), (2, 5)]);
        let built: Vec<(u32, u32)> = cache
            .records()
            .iter()
            .map(|r| (r.prototype, r.level))
            .collect();
        assert_eq!(built, [(1, 2), (2, 5)], "only the levels asked for");
        assert_eq!(
            cache.voxelization_records().len(),
            2,
            "prototype 0 never voxelized"
        );
        let a = cache.get(1, 2);
        let b = cache.get(1, 2);
        assert!(Arc::ptr_eq(&a, &b), "shared, not rebuilt");
        assert_eq!(cache.records().len(), 2);
        assert_eq!(cache.records()[0].resolution, 8);
        assert_eq!(
            cache.bytes(),
            cache.records().iter().map(|r| r.bytes).sum::<usize>()
        );
    }
}
