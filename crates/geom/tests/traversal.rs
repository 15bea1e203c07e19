//! The wide-BVH traversal against brute force: every top-level surface met one by one
//! (`World::intersect_surface`), the nearest kept, on random scenes and rays, including
//! scenes far from the origin and rays along the axes (where the f32 box test is most
//! exposed).

use candela_geom::World;
use candela_scene::RayPath;
use glam::DVec3;

fn lcg(s: &mut u64) -> f64 {
    *s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
    (*s >> 11) as f64 / (1u64 << 53) as f64
}

fn scene_text(seed: u64, n: usize, scale: f64, off: f64) -> String {
    let mut s = seed;
    let mut t = String::from("void plastic m 0 0 5 .5 .5 .5 0 0\n");
    let p = |s: &mut u64| DVec3::new(lcg(s), lcg(s), lcg(s)) * scale + off;
    for i in 0..n {
        let c = p(&mut s);
        let e = scale * (0.01 + 0.2 * lcg(&mut s).powi(3));
        match i % 5 {
            0 | 1 => {
                // triangles and quads, some axis-aligned (flat boxes)
                let flat = lcg(&mut s) < 0.4;
                let nv = 3 + (i % 2);
                let nrm = (DVec3::new(lcg(&mut s), lcg(&mut s), lcg(&mut s)) - 0.5).normalize();
                let u = nrm.any_orthonormal_vector();
                let v = nrm.cross(u);
                t += &format!("m polygon p{i} 0 0 {}", 3 * nv);
                for k in 0..nv {
                    let a = k as f64 / nv as f64 * std::f64::consts::TAU;
                    // planar: in the xy plane, or in a random one (a tilted, star-shaped outline)
                    let v = if flat { c + DVec3::new(a.cos(), a.sin(), 0.0) * e } else { c + (u * a.cos() + v * a.sin()) * e * (0.3 + lcg(&mut s)) };
                    t += &format!(" {} {} {}", v.x, v.y, v.z);
                }
                t += "\n";
            }
            2 => t += &format!("m sphere s{i} 0 0 4 {} {} {} {}\n", c.x, c.y, c.z, e * 0.5),
            3 => {
                let d = c + DVec3::new(lcg(&mut s), lcg(&mut s), lcg(&mut s)) * e;
                t += &format!("m cylinder c{i} 0 0 7 {} {} {} {} {} {} {}\n", c.x, c.y, c.z, d.x, d.y, d.z, e * 0.2);
            }
            _ => t += &format!("m ring r{i} 0 0 8 {} {} {} 0 0 1 {} {}\n", c.x, c.y, c.z, e * 0.2, e),
        }
    }
    t
}

#[test]
fn nearest_hits_equal_brute_force() {
    let dir = std::env::temp_dir().join(format!("candela-traversal-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for (seed, n, scale, off) in [(1u64, 400usize, 10.0, 0.0), (2, 1500, 3.0, 20000.0), (3, 300, 0.05, -7.0)] {
        let path = dir.join(format!("s{seed}.rad"));
        std::fs::write(&path, scene_text(seed, n, scale, off)).unwrap();
        let sc = candela_scene::load_scene(&[path.to_string_lossy().into_owned()]).unwrap();
        let w = World::build(sc, &RayPath::parse(".")).unwrap();
        let nsurf = w.geoms[0].surfaces.len();
        assert_eq!(nsurf, n);
        let mut s = seed * 77;
        let (mut hits, mut rays) = (0, 0);
        while rays < 3000 {
            let org = DVec3::new(lcg(&mut s), lcg(&mut s), lcg(&mut s)) * scale * 1.2 + off - 0.1 * scale;
            let mut d = DVec3::new(lcg(&mut s), lcg(&mut s), lcg(&mut s)) - 0.5;
            if rays % 4 == 0 { d = DVec3::new(0.0, 0.0, if rays % 8 == 0 { 1.0 } else { -1.0 }); }
            if rays % 4 == 1 { d.y = 0.0; }
            let d = d.normalize();
            rays += 1;
            let got = w.intersect(org, d, 1e10).map(|h| h.t);
            let want = (0..nsurf).filter_map(|i| w.intersect_surface(i, org, d).map(|h| (h.t, i)))
                .filter(|&(t, _)| t > 1e-7 && t <= 1e10).min_by(|a, b| a.0.total_cmp(&b.0));
            let what = |i: usize| format!("{:?} {}", w.geoms[0].surfaces[i].kind(), w.geoms[0].surfaces[i].index);
            match (got, want) {
                (Some(a), Some((b, i))) => {
                    hits += 1;
                    assert!((a - b).abs() <= 1e-9 * b.max(1.0), "seed {seed}: org {org} dir {d}: {a} vs brute force {b} ({})", what(i));
                }
                (None, None) => {}
                _ => panic!("seed {seed}: org {org} dir {d}: {got:?} vs brute force {want:?} ({})", want.map(|w| what(w.1)).unwrap_or_default()),
            }
        }
        assert!(hits > 300, "seed {seed}: only {hits} of {rays} rays hit: the test would not see a miss");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
