//! Marching cubes on a raw volume file, for scripts/mc_vs_skimage.py.
//!
//! `cargo run --release -p clem-anatomy --example mc_raw -- FILE.raw NX NY NZ SX SY SZ LEVEL [OUT.obj]`
//!
//! FILE.raw holds `NX·NY·NZ` little-endian f32 samples, x fastest (numpy's `tofile` of an array
//! shaped `(NZ, NY, NX)`); SX SY SZ are the spacings in mm (origin 0, identity direction).
//! Prints one JSON object: `vertices`, `faces`, `area_mm2`, `signed_volume_mm3`, `seconds`
//! (marching cubes only, best of `CLEM_MC_REPEAT` runs, default 3). With OUT.obj, writes the
//! mesh as Wavefront OBJ.

use clem_anatomy::marching_cubes;
use clem_geom::{DVec3, Volume};
use std::error::Error;
use std::io::Write;
use std::time::Instant;

fn main() -> Result<(), Box<dyn Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() < 8 {
        return Err("usage: mc_raw FILE.raw NX NY NZ SX SY SZ LEVEL [OUT.obj]".into());
    }
    let dims = [args[1].parse()?, args[2].parse()?, args[3].parse()?];
    let spacing = [args[4].parse()?, args[5].parse()?, args[6].parse()?];
    let level: f64 = args[7].parse()?;
    let bytes = std::fs::read(&args[0]).map_err(|e| format!("{}: {e}", args[0]))?;
    if bytes.len() % 4 != 0 {
        return Err(format!("{}: size {} is not a multiple of 4", args[0], bytes.len()).into());
    }
    let data: Vec<f32> = bytes
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect();
    let volume = Volume::new(dims, spacing, DVec3::ZERO, data)?;
    let repeat: usize = std::env::var("CLEM_MC_REPEAT")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(3)
        .max(1);
    let mut best = f64::INFINITY;
    let mut mesh = None;
    for _ in 0..repeat {
        let start = Instant::now();
        let m = marching_cubes(&volume, level)?;
        best = best.min(start.elapsed().as_secs_f64());
        mesh = Some(m);
    }
    let mesh = mesh.ok_or("no run")?;
    let p = mesh.positions();
    let signed_volume: f64 = mesh
        .triangles()
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|v| p[v as usize]);
            a.dot(b.cross(c)) / 6.0
        })
        .sum();
    if let Some(out) = args.get(8) {
        let mut w = std::io::BufWriter::new(std::fs::File::create(out)?);
        for v in p {
            writeln!(w, "v {} {} {}", v.x, v.y, v.z)?;
        }
        for t in mesh.triangles() {
            writeln!(w, "f {} {} {}", t[0] + 1, t[1] + 1, t[2] + 1)?;
        }
    }
    println!(
        "{{\"vertices\": {}, \"faces\": {}, \"area_mm2\": {}, \"signed_volume_mm3\": {}, \"seconds\": {}, \"threads\": {}}}",
        mesh.vertex_count(),
        mesh.triangle_count(),
        mesh.area_mm2(),
        signed_volume,
        best,
        rayon::current_num_threads()
    );
    Ok(())
}
