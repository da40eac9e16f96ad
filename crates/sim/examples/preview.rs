//! Renders a few piles to PNG files for a quick look: colour, sensor depth, instances.
//!
//! `cargo run -p mtgrasp-sim --release --example preview -- OUT_DIR [KIND] [SEED] [COUNT]`

use mtgrasp_sim::{PileConfig, PileKind, generate_pile};
use std::path::PathBuf;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let out = PathBuf::from(args.get(1).map(String::as_str).unwrap_or("preview"));
    let kind: PileKind = args.get(2).map(String::as_str).unwrap_or("mixed").parse()?;
    let seed: u64 = args.get(3).map(|s| s.parse()).transpose()?.unwrap_or(1);
    let count: u64 = args.get(4).map(|s| s.parse()).transpose()?.unwrap_or(4);
    std::fs::create_dir_all(&out)?;
    let cfg = PileConfig {
        kind,
        ..PileConfig::default()
    };
    for i in 0..count {
        let t = std::time::Instant::now();
        let g = generate_pile(&cfg, seed, i)?;
        let f = &g.frame;
        let (w, h) = (f.width, f.height);
        let mut rgb = image::RgbImage::from_raw(w, h, f.rgb.clone()).ok_or("size")?;
        let cam = g.state.camera()?;
        for gr in g.state.positive_grasps() {
            if let Some(c) = gr.image_corners(&cam, cfg.grasps.gripper.jaw_size) {
                for k in 0..4 {
                    let (a, b) = (c[k], c[(k + 1) % 4]);
                    let col = if k % 2 == 0 { [255, 0, 0] } else { [0, 0, 255] };
                    for s in 0..=40 {
                        let x = a.x + (b.x - a.x) * s as f64 / 40.0;
                        let y = a.y + (b.y - a.y) * s as f64 / 40.0;
                        if x >= 0.0 && y >= 0.0 && (x as u32) < w && (y as u32) < h {
                            rgb.put_pixel(x as u32, y as u32, image::Rgb(col));
                        }
                    }
                }
            }
        }
        rgb.save(out.join(format!("{i:03}_rgb.png")))?;
        let depth = image::GrayImage::from_fn(w, h, |x, y| {
            let z = f.sensor_depth[(y * w + x) as usize];
            image::Luma([if z > 0.0 {
                ((0.8 - z) / 0.4 * 255.0).clamp(0.0, 255.0) as u8
            } else {
                0
            }])
        });
        depth.save(out.join(format!("{i:03}_depth.png")))?;
        let inst = image::RgbImage::from_fn(w, h, |x, y| {
            let id = f.instance[(y * w + x) as usize] as u32;
            image::Rgb([
                (id * 67 % 256) as u8,
                (id * 137 % 256) as u8,
                (id * 211 % 256) as u8,
            ])
        });
        inst.save(out.join(format!("{i:03}_inst.png")))?;
        let s = &g.state;
        println!(
            "pile {i}: {} attempt {} settled {} ({} steps) kind ok {} objects [{}] relations {:?} grasps {} in {:?}",
            s.kind,
            s.attempt,
            s.settled,
            s.settle_steps,
            s.kind_satisfied,
            s.objects
                .iter()
                .map(|o| format!("{}:{:.2}", o.class_name, o.visibility.visible_fraction))
                .collect::<Vec<_>>()
                .join(", "),
            s.relations
                .iter()
                .map(|r| (r.parent, r.child))
                .collect::<Vec<_>>(),
            s.positive_grasps().count(),
            t.elapsed()
        );
    }
    Ok(())
}
