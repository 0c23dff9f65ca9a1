//! Writes ReF's C_N steerable bases (`ref_nets::steerable::block_basis`) for the group orders,
//! kernel sizes and dilations given, one text file each, for `bench/e2cnn_basis.py` to compare
//! against e2cnn's `sampled_basis`: the golden files cover C8's 3x3 layers only.
//!
//! `dump_basis OUT_DIR [N:KERNEL:DILATION ...]` (default: C8 at `3:1 3:2 3:4 5:1 5:2 5:4`, C4
//! and C16 at `3:1 3:2 3:4`) writes `OUT_DIR/c{N}_{trivial,regular}_{K}_{D}.txt`: the
//! dimensions on the first line, the values after.
use std::path::PathBuf;

use ref_nets::steerable::{Cyclic, FieldType, block_basis};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let out = PathBuf::from(args.next().ok_or("usage: dump_basis OUT_DIR [N:KERNEL:DILATION ...]")?);
    let mut forms: Vec<(usize, usize, usize)> = Vec::new();
    for a in args {
        let parts: Vec<&str> = a.split(':').collect();
        let [n, k, d] = parts[..] else { return Err(format!("{a}: expected N:KERNEL:DILATION").into()) };
        forms.push((n.parse()?, k.parse()?, d.parse()?));
    }
    if forms.is_empty() {
        forms = [(3, 1), (3, 2), (3, 4), (5, 1), (5, 2), (5, 4)].iter().map(|&(k, d)| (8, k, d)).collect();
        for n in [4, 16] {
            forms.extend([(n, 3, 1), (n, 3, 2), (n, 3, 4)]);
        }
    }
    std::fs::create_dir_all(&out)?;
    for (input, name) in [(FieldType::Trivial, "trivial"), (FieldType::Regular, "regular")] {
        for &(n, k, d) in &forms {
            if n < 2 || k == 0 || d == 0 {
                return Err(format!("{n}:{k}:{d}: the order must be at least 2, kernel and dilation positive").into());
            }
            let b = block_basis(Cyclic::new(n), input, k, d);
            let values: Vec<String> = b.data.iter().map(|v| format!("{v:e}")).collect();
            let [count, o, i, taps] = b.dims;
            std::fs::write(
                out.join(format!("c{n}_{name}_{k}_{d}.txt")),
                format!("{count} {o} {i} {taps}\n{}\n", values.join(" ")),
            )?;
        }
    }
    Ok(())
}
