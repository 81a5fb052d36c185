//! Any text as a case file (read with and without a preset, and with an override): a case or
//! an error naming the key, never a panic or a hang. Seed the corpus with the shipped cases:
//! `mkdir -p fuzz/corpus/case_file && cp cases/*/*.toml fuzz/corpus/case_file/`.
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::PathBuf;

fn scratch() -> PathBuf {
    let d = std::env::temp_dir().join(format!("icetank-fuzz-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join("case.toml")
}

fuzz_target!(|data: &[u8]| {
    let path = scratch();
    std::fs::write(&path, data).unwrap();
    let _ = icetank_io::case::load_case(&path, None, &[]);
    let _ = icetank_io::case::load_case(&path, Some("smoke"), &["run.duration=0.1".to_string()]);
});
