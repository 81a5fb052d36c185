//! Any bytes as an STL file: a mesh or an error, never a panic or a hang.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let path = std::path::Path::new("fuzz.stl");
    let _ = icetank_io::mesh_files::parse_mesh(data, "stl", 1.0, Default::default(), path, "structure.mesh.file");
});
