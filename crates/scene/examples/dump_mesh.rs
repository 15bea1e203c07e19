//! Print a summary of a `.rtm` mesh: `cargo run -p candela-scene --example dump_mesh -- FILE [N]`.
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let Some(path) = args.get(1) else {
        eprintln!("usage: dump_mesh FILE.rtm [N]");
        std::process::exit(2);
    };
    let n: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(10);
    match candela_scene::mesh::read_mesh(std::path::Path::new(path)) {
        Err(e) => { eprintln!("{e}"); std::process::exit(1); }
        Ok(m) => {
            println!("header {:?}\ncube {:?}\nuv limits {:?}", m.header, m.cube, m.uv_limits);
            println!("{} vertices, {} triangles, {} materials", m.vertices.len(), m.triangles.len(), m.materials.len());
            for (i, o) in m.materials.iter().enumerate().take(n) { println!("mat {i}: {} mod {:?}", o.describe(), o.modifier); }
            for t in m.triangles.iter().take(n) {
                println!("tri {:?} mat {:?}", t.v, t.mat);
                for &v in &t.v { println!("   {:?}", m.vertices[v as usize]); }
            }
        }
    }
}
