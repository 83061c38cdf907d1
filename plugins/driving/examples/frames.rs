//! Writes a picture of generated frames: `cargo run --release -p usn-driving --example frames
//! -- OUT.png [HEIGHT WIDTH]`. It shows, left to right, frames under each command (follow,
//! left, right, straight) of one generated set, scaled up 4× (or 1× at 88 × 200).

use usn_driving::{generate, world::COMMAND_NAMES, DrivingParams, NUM_COMMANDS};

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let out = args.get(1).map_or("driving-frames.png", String::as_str);
    let (height, width) = match (args.get(2), args.get(3)) {
        (Some(h), Some(w)) => (h.parse()?, w.parse()?),
        _ => (22, 50),
    };
    let params = DrivingParams {
        steps: 2000,
        height,
        width,
        ..DrivingParams::default()
    };
    let demos = generate(&params, 1)?;
    let zoom = (200 / width).max(1);
    let plane = height * width;
    // Per command, three frames from its stretches: early, middle and late in the set.
    let mut picked: Vec<Vec<usize>> = vec![Vec::new(); NUM_COMMANDS];
    for (c, frames) in picked.iter_mut().enumerate() {
        let all: Vec<usize> = (0..demos.len())
            .filter(|&i| demos.actions[i] as usize == c)
            .collect();
        anyhow::ensure!(!all.is_empty(), "no frame under {}", COMMAND_NAMES[c]);
        for k in 0..3 {
            frames.push(all[(k * 2 + 1) * all.len() / 6]);
        }
    }
    let gap = 4;
    let (cell_w, cell_h) = (width * zoom + gap, height * zoom + gap);
    let (w, h) = (cell_w * NUM_COMMANDS, cell_h * 3);
    let mut rgb = vec![255u8; w * h * 3];
    for (c, frames) in picked.iter().enumerate() {
        for (k, &i) in frames.iter().enumerate() {
            let img = demos.states.row(i);
            for r in 0..height * zoom {
                for col in 0..width * zoom {
                    let (y, x) = (k * cell_h + r, c * cell_w + col);
                    for ch in 0..3 {
                        let v = img[ch * plane + (r / zoom) * width + col / zoom];
                        rgb[(y * w + x) * 3 + ch] = (v.clamp(0.0, 1.0) * 255.0).round() as u8;
                    }
                }
            }
        }
    }
    usn_driving::png::write_rgb(std::path::Path::new(out), w, h, &rgb)?;
    println!("wrote {out}: columns {COMMAND_NAMES:?}, three frames each");
    Ok(())
}
