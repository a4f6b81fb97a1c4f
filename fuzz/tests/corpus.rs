//! The committed fuzz corpus (`fuzz/corpus/TARGET/`, made by `cargo run -p wind-driver-fuzz --
//! --write-seeds`, plus any input a fuzz run once crashed on, kept in `fuzz/regressions/TARGET/`)
//! replayed through every target: no panic, no broken property.

use std::path::Path;
use wind_fuzz::{TARGETS, run};

#[test]
fn the_committed_corpus_passes_every_target() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).to_path_buf();
    let mut replayed = 0;
    for t in TARGETS {
        for dir in ["corpus", "regressions"] {
            let Ok(entries) = std::fs::read_dir(root.join(dir).join(t)) else {
                continue;
            };
            for e in entries {
                let p = e.unwrap().path();
                let input = std::fs::read(&p).unwrap();
                run(t, &input).unwrap_or_else(|why| panic!("{}: {why}", p.display()));
                // Every prefix too: a frame or a file cut short by the network or a full disk.
                for cut in (0..input.len()).step_by(7) {
                    run(t, &input[..cut]).unwrap_or_else(|why| panic!("{} cut at {cut}: {why}", p.display()));
                }
                replayed += 1;
            }
        }
    }
    // 18 seeds: 10 frame, 1 tlog, 1 config, 2 mission, 2 world, 2 sim-commands.
    assert!(replayed >= 18, "only {replayed} corpus files");
    assert!(run("no-such-target", b"").is_err());
}
