#!/usr/bin/env python3
"""Cross-check snowfall's geometry renderer against Mitsuba 3 on one exported frame.

    pip install mitsuba numpy
    python3 tools/mitsuba_check.py CONFIG --frame K [--spp N] [--no-ambient]
                                   [--snowfall PATH] [--out DIR] [--variant V]
                                   [--sampler stratified|independent] [--noise-floor]
                                   [--occlusion]

Steps:
1. Writes a copy of the scene CONFIG with the terms a diffuse BSDF cannot model
   switched off: `shading.c_iso = 0` (light-dependent isotropic scattering) and
   `shading.c_specular = 0` (Phong specular), `light.shadows = true` (every flake
   shadows the others, as in Mitsuba), with `--no-ambient` also
   `light.ambient = 0`, with `--occlusion` `light.ambient_occlusion = true`. Everything else is the user's scene.
2. `snowfall export` of frame K of that copy (world-space OBJ + MTL, scene.json).
3. Converts scene.json and the meshes into a Mitsuba scene and renders it with direct
   light only (`direct` integrator), K's camera, `--spp` samples per pixel (the
   `stratified` sampler by default, jittered in an m x m grid as snowfall's geometry
   renderer when spp = m^2; `--sampler independent` for uniform ones) and a box
   pixel filter (Mitsuba's default `gaussian` would blur across pixels).
4. `snowfall render --renderer geometry --spp N` of the same frame of the copy.
5. Compares the two in linear radiance after the exposure, over the pixels that a
   flake covers in the Mitsuba image, and prints the RMSE, the mean flake radiance
   and their ratio; with `--noise-floor` also Mitsuba against itself with another
   seed (the error that sampling alone gives). Exit code 0 when the ratio is at most `--tolerance` (default
   0.01), 1 when it is larger, 2 for bad input.

The mapping (snowfall's surface shading, with c_iso = c_specular = 0, is
`albedo (I Kd C_d cos(theta) + I_a C_d Kd)` on the side facing the eye):
- each OBJ material becomes a `twosided` BSDF of two `diffuse` BSDFs, front
  reflectance `albedo C_d Kd` and back `albedo C_d Kd_back`;
- the light becomes a `directional` emitter along `light.direction` with irradiance
  `pi I` (a diffuse BSDF of reflectance rho reflects `rho E cos(theta) / pi`);
- the ambient term `I_a C_d Kd` becomes a `constant` environment of radiance `I_a`,
  hidden from the camera (`hide_emitters`). Mitsuba occludes it where the geometry
  hides the sky; snowfall only with `light.ambient_occlusion` (`--occlusion` sets
  it in the copy): use `--no-ambient` or `--occlusion` to compare what both model;
- the sky that camera rays see is snowfall's screen-space gradient
  (`top + (bottom - top) (y + 0.5) / height` per pixel row), laid under the Mitsuba
  image with its alpha, since it is not an environment;
- the camera is a pinhole at `camera.position` looking at `camera.target` with
  `camera.up`, vertical field of view `camera.fov_y_deg`, `width` x `height`;
- Mitsuba's scene is written in millimetres about the centre of the flakes' bounding
  box (`mitsuba_frame`): Mitsuba starts its shadow rays `(1 + max |p|) 8.9e-5` scene
  units off the surface, 0.09 mm in world metres, through which light leaked between
  close crystals and at the line where two plates cross;
- Mitsuba's pixels are multiplied by the exposure and clipped to [0, 1], as
  snowfall's PNG frames are; snowfall's PNG is decoded from sRGB to linear.
"""

import argparse
import glob
import json
import math
import os
import subprocess
import sys
import tempfile
import tomllib


def fail(message):
    print(f"error: {message}", file=sys.stderr)
    sys.exit(2)


def toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {toml_value(x)}" for k, x in v.items()) + " }"
    raise ValueError(f"cannot write {v!r} as TOML")


def toml_text(doc):
    """A TOML document for the tables of a scene file (one level of sections, the
    array of tables [[object]], inline tables below that)."""
    lines = []
    for name, value in doc.items():
        if isinstance(value, dict):
            lines.append(f"[{name}]")
            lines += [f"{k} = {toml_value(v)}" for k, v in value.items()]
        elif isinstance(value, list) and value and all(isinstance(x, dict) for x in value):
            for item in value:
                lines.append(f"[[{name}]]")
                lines += [f"{k} = {toml_value(v)}" for k, v in item.items()]
        else:
            lines.insert(0, f"{name} = {toml_value(value)}")
    return "\n".join(lines) + "\n"


def comparable_config(config, out_dir, ambient, occlusion=False):
    """The scene with the terms a diffuse BSDF cannot model switched off, written to
    out_dir (mesh paths made absolute)."""
    try:
        with open(config, "rb") as f:
            doc = tomllib.load(f)
    except (OSError, tomllib.TOMLDecodeError) as e:
        fail(f"{config}: {e}")
    base = os.path.dirname(os.path.abspath(config))
    for obj in doc.get("object", []):
        if "path" in obj:
            obj["path"] = os.path.join(base, obj["path"])
    shading = doc.setdefault("shading", {})
    shading["c_iso"] = 0.0
    shading["c_specular"] = 0.0
    # Mitsuba's light is shadowed by every flake, as snowfall's with shadows on.
    doc.setdefault("light", {})["shadows"] = True
    if not ambient:
        doc["light"]["ambient"] = 0.0
    if occlusion:
        doc["light"]["ambient_occlusion"] = True
    # One image: the geometry renderer reads no texture, but a list of methods would
    # still name one frame per method.
    method = doc.get("texture", {}).get("method")
    if isinstance(method, list) and method:
        doc["texture"]["method"] = method[0]
    stem = os.path.splitext(os.path.basename(config))[0]
    doc.setdefault("scene", {}).setdefault("name", stem.replace(".", "_"))
    path = os.path.join(out_dir, "scene.toml")
    with open(path, "w") as f:
        f.write(toml_text(doc))
    return path


def run(cmd):
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        fail(f"{' '.join(cmd)} exited {r.returncode}: {r.stderr.strip()}")
    return r


def read_materials(path):
    """name -> (Kd, Kd_back) from an MTL file written by snowfall export."""
    out, name = {}, None
    with open(path) as f:
        for line in f:
            p = line.split()
            if not p or p[0].startswith("#"):
                continue
            if p[0] == "newmtl":
                name = p[1]
                out[name] = [[1.0] * 3, [1.0] * 3]
            elif p[0] == "Kd" and name:
                out[name][0] = [float(x) for x in p[1:4]]
            elif p[0] == "Kd_back" and name:
                out[name][1] = [float(x) for x in p[1:4]]
    return out


def read_obj(obj_path, faded=()):
    """Vertices (world metres, as floats) and faces per (material, flake) of an OBJ
    file written by snowfall export: `flake` is the id of a flake in `faded`, None
    for every other flake's faces. Faces without a material are snow."""
    verts, faces = [], {}
    current, flake = "snow", None
    with open(obj_path) as f:
        for line in f:
            if line.startswith("v "):
                verts.append([float(x) for x in line.split()[1:4]])
            elif line.startswith("o flake_"):
                flake = int(line.split("_", 1)[1])
                flake = flake if flake in faded else None
            elif line.startswith("usemtl"):
                current = line.split()[1]
            elif line.startswith("f "):
                faces.setdefault((current, flake), []).append(line)
    return verts, faces


def mitsuba_frame(verts):
    """The frame the Mitsuba scene is written in: `(p - centre) * MM`, the centre
    that of the flakes' bounding box. Mitsuba 3's scalar variants trace in float32
    and start every shadow ray `(1 + max |p|) * 8.9e-5` scene units off the surface
    (`math::RayEpsilon`): in world metres that is 0.09 mm, a sizeable part of a
    flake, and the light leaked through every gap below it (between the crystals of
    an aggregate, at the line where two plates cross) and moved shadow edges. In
    millimetres about the flakes' centre the offset is `8.9e-5` of the distance from
    that centre, plus 0.09 um. Radiance does not change with the unit."""
    if not verts:
        return [0.0, 0.0, 0.0]
    lo = [min(v[i] for v in verts) for i in range(3)]
    hi = [max(v[i] for v in verts) for i in range(3)]
    return [0.5 * (a + b) for a, b in zip(lo, hi)]


MM = 1000.0


def to_mitsuba(p, centre):
    return [(p[i] - centre[i]) * MM for i in range(3)]


def split_by_material(obj_path, out_dir, faded=()):
    """One OBJ file per (material, flake) of `read_obj` (the faces that use it, in the
    frame of `mitsuba_frame`), so that Mitsuba can give each its own BSDF and leave a
    faded flake out. Returns the files and the frame's centre (world metres)."""
    verts, faces = read_obj(obj_path, faded)
    centre = mitsuba_frame(verts)
    lines = ["v %.17g %.17g %.17g\n" % tuple(to_mitsuba(v, centre)) for v in verts]
    files = {}
    for i, (key, fs) in enumerate(sorted(faces.items(), key=lambda kv: (kv[0][0], kv[0][1] or -1))):
        path = os.path.join(out_dir, f"mesh_{i}_{key[0]}.obj")
        with open(path, "w") as f:
            if key[1] is None:
                f.writelines(lines)
                f.writelines(fs)
            else:
                # A faded flake's own vertices only, renumbered (its faces' indices
                # are those of the whole file).
                used = sorted({int(w.split("/")[0]) for l in fs for w in l.split()[1:]})
                new = {v: k + 1 for k, v in enumerate(used)}
                f.writelines(lines[v - 1] for v in used)
                for l in fs:
                    f.write("f " + " ".join(str(new[int(w.split("/")[0])]) for w in l.split()[1:]) + "\n")
        files[key] = path
    return files, centre


# Mitsuba renders in which each faded flake is present or not, averaged.
PASSES = 16


def present(flake, opacity, k, passes=PASSES):
    """Whether faded `flake` of `opacity` is in pass `k` of `passes`: in a share
    `opacity` of the passes (stratified, from an offset hashed from its id, so that
    different flakes are present in different passes), so the average over the
    passes sees it as snowfall's stochastic transparency does: for camera, shadow
    and sky rays alike."""
    u = ((flake * 2654435761) % 4294967296) / 4294967296.0
    return (k / passes + u) % 1.0 < opacity


def sampler_dict(sampler, spp, seed):
    """Mitsuba's pixel sampler. `stratified` (the default) jitters one sample in each
    cell of an m x m grid of the pixel when spp = m^2, as snowfall's geometry renderer
    does, so that the two converge alike at the edges; `independent` draws uniform
    positions (its noise on a partly covered pixel is 2-4x snowfall's at 256 spp)."""
    d = {"type": sampler, "sample_count": spp, "seed": seed}
    if sampler == "stratified":
        d["jitter"] = True
    return d


def mitsuba_image(scene_json, mesh_dir, spp, ambient, variant, sampler="stratified", seed=0):
    import mitsuba as mi
    import numpy as np

    mi.set_variant(variant)
    with open(scene_json) as f:
        s = json.load(f)
    cam, light, sky, sh = s["camera"], s["light"], s["sky"], s["shading"]
    albedo = sh["albedo"]
    cd = sh["c_diffuse"]
    materials = read_materials(os.path.join(mesh_dir, s["mesh"]["materials"]))
    # The flakes snowfall fades at the ends of [near, far] (scene.json "faded"): a
    # camera sample sees one with probability its opacity. Mitsuba's mask BSDF would
    # not do (its direct integrator neither continues a camera ray through it nor lets
    # a shadow ray pass), so the image is the mean of PASSES renders of spp / PASSES
    # samples each, with each faded flake in a share of them equal to its opacity.
    opacity = {f["flake"]: f["opacity"] for f in s.get("faded", [])}
    meshes, centre = split_by_material(
        os.path.join(mesh_dir, s["mesh"]["file"]), mesh_dir, set(opacity)
    )
    passes = min(PASSES, spp) if opacity else 1
    scene = {
        "type": "scene",
        # BSDF samples estimate the constant environment with little noise (for a
        # diffuse surface, without any); the directional light takes the emitter
        # sample.
        "integrator": {
            "type": "direct",
            "hide_emitters": True,
            "emitter_samples": 1,
            "bsdf_samples": 4,
        },
        "sensor": {
            "type": "perspective",
            "fov": cam["fov_y_deg"],
            "fov_axis": "y",
            "near_clip": 1e-4 * MM,
            "far_clip": 1e4 * MM,
            "to_world": mi.ScalarTransform4f.look_at(
                origin=to_mitsuba(cam["position"], centre),
                target=to_mitsuba(cam["target"], centre),
                up=cam["up"],
            ),
            "film": {
                "type": "hdrfilm",
                "width": cam["width"],
                "height": cam["height"],
                "pixel_format": "rgba",
                "rfilter": {"type": "box"},
            },
            "sampler": sampler_dict(sampler, spp // passes, seed),
        },
        "light": {
            "type": "directional",
            "direction": light["direction"],
            "irradiance": {"type": "rgb", "value": [math.pi * light["intensity"]] * 3},
        },
    }
    if ambient and light["ambient"] > 0:
        scene["sky"] = {
            "type": "constant",
            "radiance": {"type": "rgb", "value": [light["ambient"]] * 3},
        }
    rho = lambda kd: [min(1.0, albedo[c] * cd * kd[c]) for c in range(3)]
    rgb, alpha = 0.0, 0.0
    for k in range(passes):
        shapes = dict(scene)
        shapes["sensor"] = dict(scene["sensor"])
        shapes["sensor"]["sampler"] = sampler_dict(sampler, spp // passes, seed * passes + k)
        for i, ((name, flake), path) in enumerate(sorted(meshes.items(), key=lambda kv: str(kv[0]))):
            if flake is not None and not present(flake, opacity[flake], k, passes):
                continue
            front, back = materials.get(name, [[1.0] * 3, [1.0] * 3])
            shapes[f"mesh_{i}"] = {
                "type": "obj",
                "filename": path,
                "face_normals": True,
                "bsdf": {
                    "type": "twosided",
                    "front": {"type": "diffuse", "reflectance": {"type": "rgb", "value": rho(front)}},
                    "back": {"type": "diffuse", "reflectance": {"type": "rgb", "value": rho(back)}},
                },
            }
        img = np.array(mi.render(mi.load_dict(shapes)), dtype=np.float64)
        a = img[..., 3:4]
        if "sky" in shapes:
            # With an environment every ray counts as covered in the alpha channel:
            # the flakes' coverage comes from the same scene without it.
            del shapes["sky"]
            a = np.array(mi.render(mi.load_dict(shapes)), dtype=np.float64)[..., 3:4]
        rgb = rgb + img[..., :3] / passes
        alpha = alpha + a / passes
    h = cam["height"]
    v = (np.arange(h, dtype=np.float64) + 0.5) / h
    top, bottom = np.array(sky["top"]), np.array(sky["bottom"])
    sky_rows = top[None, :] + (bottom - top)[None, :] * v[:, None]
    out = rgb + (1.0 - alpha) * sky_rows[:, None, :]
    exposure = sh["exposure"]
    return np.clip(out * exposure, 0.0, 1.0), alpha[..., 0]


def snowfall_image(path, variant):
    import mitsuba as mi
    import numpy as np

    mi.set_variant(variant)
    bmp = mi.Bitmap(path).convert(
        mi.Bitmap.PixelFormat.RGB, mi.Struct.Type.Float32, srgb_gamma=False
    )
    return np.array(bmp, dtype=np.float64)


def block_ratio(a, b, flake, k=4):
    """RMSE of the k x k block means of a - b over the blocks holding a flake pixel,
    as a share of b's mean there: sampling noise falls about k-fold, an error that
    moves light across pixels does not."""
    import numpy as np

    h, w = (flake.shape[0] // k) * k, (flake.shape[1] // k) * k
    blocks = lambda x: x[:h, :w].reshape(h // k, k, w // k, k, -1).mean(axis=(1, 3))
    keep = flake[:h, :w].reshape(h // k, k, w // k, k).any(axis=(1, 3))
    d = (blocks(a) - blocks(b))[keep]
    return float(np.sqrt(np.mean(d * d)) / max(float(np.mean(blocks(b)[keep])), 1e-12))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("config")
    ap.add_argument("--frame", type=int, default=0)
    ap.add_argument("--spp", type=int, default=256)
    ap.add_argument("--no-ambient", action="store_true")
    ap.add_argument("--snowfall", default="target/release/snowfall")
    ap.add_argument("--out", default=None)
    ap.add_argument("--variant", default="scalar_rgb")
    ap.add_argument("--tolerance", type=float, default=0.01)
    ap.add_argument("--sampler", default="stratified", choices=["stratified", "independent"])
    ap.add_argument("--occlusion", action="store_true",
                    help="snowfall's ambient term occluded as Mitsuba's sky "
                         "(light.ambient_occlusion = true)")
    ap.add_argument("--noise-floor", action="store_true",
                    help="also render Mitsuba with another seed and print the RMSE "
                         "of Mitsuba against itself")
    a = ap.parse_args()
    if a.spp < 1:
        fail("--spp: allowed: a whole number >= 1")
    if not os.path.isfile(a.config):
        fail(f"{a.config}: no such file")
    if not os.access(a.snowfall, os.X_OK):
        fail(f"--snowfall: {a.snowfall} is not an executable (build it: cargo build --release)")
    try:
        import mitsuba  # noqa: F401
        import numpy  # noqa: F401
    except ImportError as e:
        fail(f"{e.name} is not installed: pip install mitsuba numpy")
    out = a.out or tempfile.mkdtemp(prefix="mitsuba-check-")
    os.makedirs(out, exist_ok=True)
    ambient = not a.no_ambient
    config = comparable_config(a.config, out, ambient, a.occlusion)
    export = os.path.join(out, "export")
    run([a.snowfall, "export", config, "--frame", str(a.frame), "--out", export, "--quiet"])
    frames = os.path.join(out, "frames")
    for old in glob.glob(os.path.join(frames, "frame_*.png")):
        os.remove(old)  # a previous run's frames in the same --out
    run([a.snowfall, "render", config, "--renderer", "geometry", "--spp", str(a.spp),
         "--frames", str(a.frame), "--out", frames, "--force", "--quiet"])
    pngs = sorted(glob.glob(os.path.join(frames, "frame_*.png")))
    if len(pngs) != 1:
        fail(f"expected one frame in {frames}, found {len(pngs)}")
    ours = snowfall_image(pngs[0], a.variant)
    scene_json = os.path.join(export, "scene.json")
    theirs, alpha = mitsuba_image(scene_json, export, a.spp, ambient, a.variant, a.sampler, 0)
    import numpy as np

    flake = alpha > 0.5
    n = int(flake.sum())
    if n == 0:
        fail("no flake pixel in the Mitsuba image: nothing to compare")
    d = (ours - theirs)[flake]
    rmse = float(np.sqrt(np.mean(d * d)))
    mean = float(np.mean(theirs[flake]))
    bias = float(np.mean(ours[flake]) - mean)
    ratio = rmse / max(mean, 1e-12)
    print(f"frame {a.frame} of {a.config}: {n} flake pixels, {a.spp} spp, "
          f"ambient {'on' if ambient else 'off'}")
    print(f"mean flake radiance (Mitsuba, after exposure): {mean:.5f}")
    print(f"RMSE snowfall - Mitsuba: {rmse:.5f} ({100 * ratio:.2f} % of the mean), "
          f"bias {bias:+.5f}")
    print(f"after 4 x 4 averaging: {100 * block_ratio(ours, theirs, flake):.2f} % of the mean")
    if a.noise_floor:
        again, _ = mitsuba_image(scene_json, export, a.spp, ambient, a.variant, a.sampler, 1)
        e = (again - theirs)[flake]
        floor = float(np.sqrt(np.mean(e * e)))
        print(f"noise floor: Mitsuba against itself (another seed) {floor:.5f} "
              f"({100 * floor / max(mean, 1e-12):.2f} % of the mean; after 4 x 4 averaging "
              f"{100 * block_ratio(again, theirs, flake):.2f} %)")
    np.save(os.path.join(out, "difference.npy"), ours - theirs)
    print(f"files: {out}")
    sys.exit(0 if ratio <= a.tolerance else 1)


if __name__ == "__main__":
    main()
