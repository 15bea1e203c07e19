//! Shared helpers for the material tests: write a tiny scene, trace rays with
//! real Radiance (`oconv` + `rtrace`) and with candela's library, compare.
#![allow(dead_code)]

use candela_render::{PrimaryRay, RenderParams, Renderer, TraceMode};
use candela_scene::RayPath;
use glam::DVec3;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// Radiance options every comparison uses: direct light only, no jitter,
/// no source subdivision, every shadow ray tested, fixed random numbers.
pub const OPTS: &[&str] = &["-ab", "0", "-av", "0", "0", "0", "-dj", "0", "-ds", "0", "-dt", "0", "-dc", "1", "-u-"];

/// Find `name` on PATH.
fn which(name: &str) -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path).map(|d| d.join(name)).find(|p| p.is_file())
}

/// Where Radiance's library (rayinit.cal) is: a RAYPATH entry or `<bin>/../lib`.
fn radiance_lib(rtrace: &Path) -> Option<PathBuf> {
    if let Ok(rp) = std::env::var("RAYPATH") {
        for d in rp.split(':') {
            let p = Path::new(d);
            if !d.is_empty() && p.join("rayinit.cal").is_file() { return Some(p.to_path_buf()); }
        }
    }
    let lib = rtrace.parent()?.parent()?.join("lib");
    lib.join("rayinit.cal").is_file().then_some(lib)
}

/// The corpus' Radiance library copy (fonts, pictures), if present.
pub fn corpus_radlib() -> Option<PathBuf> {
    let here = Path::new(env!("CARGO_MANIFEST_DIR"));
    [here.join("../../../shared/corpus/radlib"), here.join("../../shared/corpus/radlib"), PathBuf::from("/work/shared/corpus/radlib")]
        .into_iter().find(|up| up.join("helvet.fnt").is_file())
}

/// A test directory with its scene and the tools to render it.
pub struct Case {
    pub dir: PathBuf,
    rtrace: PathBuf,
    oconv: PathBuf,
    pub raypath: String,
}

impl Case {
    /// Set up `files` (name, contents) in a fresh directory; `None` (with a
    /// message) if real Radiance is not available.
    pub fn new(name: &str, files: &[(&str, &[u8])]) -> Option<Case> {
        let (Some(rtrace), Some(oconv)) = (which("rtrace"), which("oconv")) else {
            eprintln!("skipping {name}: rtrace/oconv not on PATH (source /work/radenv.sh)");
            return None;
        };
        let Some(lib) = radiance_lib(&rtrace) else {
            eprintln!("skipping {name}: Radiance library (rayinit.cal) not found");
            return None;
        };
        let dir = std::env::temp_dir().join(format!("candela_mat_{name}_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("temp dir");
        for (n, c) in files { std::fs::write(dir.join(n), c).expect("write test file"); }
        let mut raypath = format!("{}:{}", dir.display(), lib.display());
        if let Some(r) = corpus_radlib() { raypath.push_str(&format!(":{}", r.display())); }
        Some(Case { dir, rtrace, oconv, raypath })
    }

    /// Whether a file can be found along this case's RAYPATH.
    pub fn has(&self, name: &str) -> bool { RayPath::parse(&self.raypath).find(name).is_some() }

    /// Make octree `oct` from `rad` in the case directory (`oconv -f`, for instances).
    pub fn oconv_frozen(&self, rad: &str, oct: &str) {
        let out = Command::new(&self.oconv).args(["-f", rad]).current_dir(&self.dir).env("RAYPATH", &self.raypath)
            .output().expect("run oconv");
        assert!(out.status.success(), "oconv failed: {}", String::from_utf8_lossy(&out.stderr));
        std::fs::write(self.dir.join(oct), &out.stdout).expect("write octree");
    }

    /// Real rtrace's `-ov` values for `rays` (origin, direction) on `scene`.
    pub fn rtrace(&self, scene: &str, rays: &[(DVec3, DVec3)], extra: &[&str]) -> Vec<DVec3> {
        let oct = self.dir.join("scene.oct");
        let out = Command::new(&self.oconv).arg(scene).current_dir(&self.dir).env("RAYPATH", &self.raypath)
            .output().expect("run oconv");
        assert!(out.status.success(), "oconv failed: {}", String::from_utf8_lossy(&out.stderr));
        std::fs::write(&oct, &out.stdout).expect("write octree");
        let mut input = String::new();
        for (o, d) in rays { input.push_str(&format!("{:.17e} {:.17e} {:.17e} {:.17e} {:.17e} {:.17e}\n", o.x, o.y, o.z, d.x, d.y, d.z)); }
        // input from a file: writing a pipe while rtrace fills its output pipe would deadlock
        let rays_file = self.dir.join("rays.txt");
        std::fs::write(&rays_file, &input).expect("write rays");
        let child = Command::new(&self.rtrace).args(["-h", "-ov"]).args(OPTS).args(extra).arg(&oct)
            .current_dir(&self.dir).env("RAYPATH", &self.raypath)
            .stdin(Stdio::from(std::fs::File::open(&rays_file).expect("open rays")))
            .stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().expect("run rtrace");
        let out = child.wait_with_output().expect("rtrace output");
        assert!(out.status.success(), "rtrace failed: {}", String::from_utf8_lossy(&out.stderr));
        let v: Vec<f64> = String::from_utf8_lossy(&out.stdout).split_whitespace().map(|w| w.parse().expect("number")).collect();
        assert_eq!(v.len(), rays.len() * 3, "rtrace output count");
        v.chunks(3).map(|c| DVec3::new(c[0], c[1], c[2])).collect()
    }

    /// candela's renderer for `scene` with the comparison options (plus `tweak`).
    pub fn renderer(&self, scene: &str, tweak: impl FnOnce(&mut RenderParams)) -> Result<Renderer, String> {
        let rp = RayPath::parse(&self.raypath);
        let path = self.dir.join(scene).to_string_lossy().into_owned();
        let s = candela_scene::load_scene(&[path]).map_err(|e| e.to_string())?;
        let world = candela_geom::World::build(s, &rp).map_err(|e| e.to_string())?;
        let mut p = RenderParams::rtrace();
        p.ab = 0;
        p.av = [0.0; 3];
        p.dj = 0.0;
        p.ds = 0.0;
        p.dt = 0.0;
        p.dc = 1.0;
        p.uncorrelated = false;
        p.nproc = 1;
        tweak(&mut p);
        Renderer::new(world, p, &rp).map_err(|e| e.to_string())
    }

    /// candela's values for `rays`.
    pub fn candela(&self, rd: &Renderer, rays: &[(DVec3, DVec3)]) -> Vec<DVec3> {
        let mut t = candela_render::trace::Tls::new(rd.sources.list.len());
        rays.iter().enumerate().map(|(i, (o, d))| {
            let pr = PrimaryRay { org: *o, dir: d.normalize(), rmax: 0.0, index: i as u64 };
            rd.trace_primary(&pr, TraceMode::Value, &mut t).value
        }).collect()
    }
}

impl Drop for Case {
    fn drop(&mut self) {
        if std::env::var_os("CANDELA_KEEP_TEST_DIRS").is_none() { let _ = std::fs::remove_dir_all(&self.dir); }
    }
}

/// Compare per channel: |a-b| <= rel*max(|a|,|b|) + abs. Panics with the worst rays.
pub fn assert_close(what: &str, rays: &[(DVec3, DVec3)], want: &[DVec3], got: &[DVec3], rel: f64, abs: f64) {
    let mut bad = Vec::new();
    for (i, (w, g)) in want.iter().zip(got).enumerate() {
        for c in 0..3 {
            let (a, b) = (w[c], g[c]);
            if (a - b).abs() > rel * a.abs().max(b.abs()) + abs {
                bad.push(format!("ray {i} {:?}: rtrace {w:?} candela {g:?}", rays[i]));
                break;
            }
        }
    }
    assert!(bad.is_empty(), "{what}: {} of {} rays differ:\n{}", bad.len(), want.len(), bad.iter().take(10).cloned().collect::<Vec<_>>().join("\n"));
}

/// Rays looking at point `p` on the plane z=0 from above, at polar angles
/// `thetas` (degrees) and azimuths `phis`, from distance 2; `below` looks up from under it.
pub fn rays_at(p: DVec3, thetas: &[f64], phis: &[f64], below: bool) -> Vec<(DVec3, DVec3)> {
    let mut v = Vec::new();
    for &th in thetas {
        for &ph in phis {
            let (t, f) = (th.to_radians(), ph.to_radians());
            let mut d = DVec3::new(t.sin() * f.cos(), t.sin() * f.sin(), t.cos());
            if below { d.z = -d.z; }
            v.push((p + d * 2.0, -d));
        }
    }
    v
}

/// A grid of rays straight down onto z=0 over [x0,x1]×[y0,y1].
pub fn grid_down(x0: f64, x1: f64, y0: f64, y1: f64, nx: usize, ny: usize) -> Vec<(DVec3, DVec3)> {
    let mut v = Vec::new();
    for j in 0..ny {
        for i in 0..nx {
            let x = x0 + (x1 - x0) * (i as f64 + 0.5) / nx as f64;
            let y = y0 + (y1 - y0) * (j as f64 + 0.5) / ny as f64;
            v.push((DVec3::new(x, y, 1.0), DVec3::new(0.0, 0.0, -1.0)));
        }
    }
    v
}
