//! Hostile input: random bytes as meshes, random edits of case files. Only errors, never a
//! panic or a hang (proptest; the case count is the fuzzing budget of CI).

use icetank_io::case::load_case;
use icetank_io::mesh_files::load_mesh;
use proptest::prelude::*;
use std::path::{Path, PathBuf};

fn dir() -> PathBuf {
    let d = std::env::temp_dir().join(format!("icetank-fuzz-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn cases_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../cases")
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, ..ProptestConfig::default() })]

    #[test]
    fn random_bytes_are_no_mesh(bytes in prop::collection::vec(any::<u8>(), 0..2048), ascii in any::<bool>()) {
        let d = dir();
        for ext in ["stl", "obj"] {
            let p = d.join(format!("random.{ext}"));
            let mut data = bytes.clone();
            if ascii && ext == "stl" {
                data.splice(0..0, b"solid x\n".iter().copied());
            }
            std::fs::write(&p, &data).unwrap();
            let _ = load_mesh(&p, 1.0, Default::default(), "structure.mesh.file");
        }
    }

    #[test]
    fn random_binary_stl_headers_are_checked(count in any::<u32>(), tris in prop::collection::vec(any::<f32>(), 0..120)) {
        let d = dir();
        let p = d.join("header.stl");
        let mut data = vec![0u8; 80];
        data.extend_from_slice(&count.to_le_bytes());
        for (k, v) in tris.iter().enumerate() {
            data.extend_from_slice(&v.to_le_bytes());
            if k % 12 == 11 {
                data.extend_from_slice(&[0, 0]);
            }
        }
        std::fs::write(&p, &data).unwrap();
        let _ = load_mesh(&p, 1.0, Default::default(), "structure.mesh.file");
    }

    #[test]
    fn random_obj_records_are_checked(lines in prop::collection::vec(("[vf]", prop::collection::vec(-5i64..20, 0..5)), 0..40)) {
        let d = dir();
        let p = d.join("records.obj");
        let text: String = lines.iter().map(|(k, v)| format!("{k} {}\n", v.iter().map(|x| x.to_string()).collect::<Vec<_>>().join(" "))).collect();
        std::fs::write(&p, text).unwrap();
        let _ = load_mesh(&p, 1.0, Default::default(), "structure.mesh.file");
    }

    /// Random edits of a real case: a line replaced by junk, a value by a random literal, or a
    /// random key added.
    #[test]
    fn random_case_edits_give_errors_not_panics(
        line in 0usize..60,
        kind in 0u8..3,
        junk in "[ -~]{0,24}",
        value in prop_oneof![Just("-1".to_string()), Just("1e308".to_string()), Just("nan".to_string()), Just("\"x\"".to_string()), Just("[]".to_string()), Just("{}".to_string()), "-?[0-9]{1,6}(\\.[0-9]{1,3})?"],
    ) {
        let base = std::fs::read_to_string(cases_dir().join("cssrc/base-cylinder.toml")).unwrap();
        let mut lines: Vec<String> = base.lines().map(String::from).collect();
        let k = line % lines.len();
        match kind {
            0 => lines[k] = junk.clone(),
            1 => {
                if let Some((key, _)) = lines[k].clone().split_once('=') {
                    lines[k] = format!("{key}= {value}");
                }
            }
            _ => lines.insert(k, format!("{} = {value}", junk.replace(['=', '[', ']', '"', '#', '\''], "_").trim().replace(' ', "_"))),
        }
        let p = dir().join("edited.toml");
        std::fs::write(&p, lines.join("\n")).unwrap();
        let _ = load_case(&p, Some("smoke"), &[]);
        let _ = load_case(&p, None, &[format!("run.duration={value}")]);
    }
}
