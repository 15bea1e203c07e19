//! `.rtm` reading: the corpus's woman.rtm, and a small OBJ compiled by obj2mesh
//! whose positions, normals, uv and materials are known.

mod common;

use candela_scene::mesh::read_mesh;
use candela_scene::ObjType;

#[test]
fn woman_rtm() {
    let Some(corpus) = common::corpus_dir() else {
        eprintln!("woman_rtm: SKIPPED (corpus not found)");
        return;
    };
    let m = read_mesh(&corpus.join("rt_mesh/woman.rtm")).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(m.triangles.len(), 49_667);
    assert_eq!(m.vertices.len(), 26_391);
    assert!(m.header.iter().any(|h| h.contains("obj2mesh")), "{:?}", m.header);
    let c = m.cube;
    for v in &m.vertices {
        for k in 0..3 {
            assert!(v.p[k] >= c.org[k] && v.p[k] <= c.org[k] + c.size, "{:?} outside {:?}", v.p, c);
        }
        if let Some(n) = v.n {
            let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
            assert!((l - 1.0).abs() < 1e-4, "normal {n:?}");
        }
    }
    assert!(!m.materials.is_empty());
    assert!(m.materials.iter().all(|o| !o.otype.is_geometry()));
    for t in &m.triangles {
        assert!(t.v.iter().all(|&i| (i as usize) < m.vertices.len()));
        assert!(t.v[0] != t.v[1] && t.v[1] != t.v[2] && t.v[0] != t.v[2]);
        let mat = t.mat.expect("woman.rtm has materials") as usize;
        assert!(mat < m.materials.len());
    }
    let used: std::collections::BTreeSet<u32> = m.triangles.iter().filter_map(|t| t.mat).collect();
    eprintln!("woman.rtm: {} materials ({} used), cube {:?}, {} with normals, {} with uv",
        m.materials.len(), used.len(), c,
        m.vertices.iter().filter(|v| v.n.is_some()).count(), m.vertices.iter().filter(|v| v.uv.is_some()).count());
}

const OBJ: &str = "\
v 0 0 0
v 1 0 0
v 1 1 0
v 0 1 0.5
vn 0 0 1
vn 0.6 0 0.8
vn 0 -0.6 0.8
vt 0 0
vt 1 0
vt 1 1
vt 0.25 0.75
usemtl red
f 1/1/1 2/2/2 3/3/3
usemtl blue
f 1/1/1 3/3/3 4/4/2
f 1 2 4
";

#[test]
fn obj2mesh_round_trip() {
    let Some((corpus, bin)) = common::setup("obj2mesh_round_trip") else { return };
    let tmp = common::tmpdir("mesh");
    std::fs::write(tmp.join("t.obj"), OBJ).unwrap();
    std::fs::write(tmp.join("t.mat"), "void plastic red 0 0 5 .8 .1 .1 0 0\nvoid plastic blue 0 0 5 .1 .1 .8 0 0\n").unwrap();
    let rtm = tmp.join("t.rtm");
    let args: Vec<String> = ["-a", "t.mat", "t.obj", "t.rtm"].iter().map(|s| s.to_string()).collect();
    assert!(common::run_text(&bin, "obj2mesh", &args, &tmp, &corpus).is_some(), "obj2mesh failed");
    let m = read_mesh(&rtm).unwrap_or_else(|e| panic!("{e}"));
    let pos = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.5]];
    let nrm = [[0.0, 0.0, 1.0], [0.6, 0.0, 0.8], [0.0, -0.6, 0.8]];
    let tex = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.25, 0.75]];
    // (v, vt, vn) per face corner, 0-based; None = not given
    let faces: [[(usize, Option<usize>, Option<usize>); 3]; 3] = [
        [(0, Some(0), Some(0)), (1, Some(1), Some(1)), (2, Some(2), Some(2))],
        [(0, Some(0), Some(0)), (2, Some(2), Some(2)), (3, Some(3), Some(1))],
        [(0, None, None), (1, None, None), (3, None, None)],
    ];
    assert_eq!(m.materials.len(), 2);
    assert_eq!(m.materials[0].name, "red");
    assert_eq!(m.materials[1].otype, ObjType::Plastic);
    assert_eq!(m.triangles.len(), 3);
    let res = m.cube.size / 4294967296.0;
    let near = |a: [f64; 3], b: [f64; 3]| (0..3).all(|j| (a[j] - b[j]).abs() <= res);
    // obj2mesh does not keep the face order; find each face's triangle by its corners
    for (f, mat) in faces.iter().zip([0, 1, 1]) {
        let t = m.triangles.iter().find(|t| (0..3).all(|k| near(m.vertices[t.v[k] as usize].p, pos[f[k].0])))
            .unwrap_or_else(|| panic!("no triangle for face {f:?}"));
        assert_eq!(t.mat, Some(mat));
        for (k, &(vi, ti, ni)) in f.iter().enumerate() {
            let v = &m.vertices[t.v[k] as usize];
            assert!(near(v.p, pos[vi]));
            match (ni, v.n) {
                (Some(n), Some(got)) => assert!((0..3).all(|j| (got[j] - nrm[n][j]).abs() < 2e-4), "{got:?} vs {:?}", nrm[n]),
                (None, None) => {}
                (a, b) => panic!("normal {a:?} vs {b:?}"),
            }
            match (ti, v.uv) {
                (Some(i), Some(got)) => assert!((0..2).all(|j| (got[j] - tex[i][j]).abs() < 1e-6), "{got:?} vs {:?}", tex[i]),
                (None, None) => {}
                // obj2mesh may store (0,0) for a vertex without uv
                (None, Some(_)) => {}
                (a, b) => panic!("uv {a:?} vs {b:?}"),
            }
        }
    }
    let _ = std::fs::remove_dir_all(&tmp);
}
