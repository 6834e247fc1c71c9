//! Every WGSL file parses and validates with naga (wgpu's own front end), no
//! GPU needed; every file under shaders/ is known to the expander.
#![cfg(feature = "gpu")]

use auvnav::backend::gpu::shaders::{expand, kernel_source, KERNELS, SHARED};
use wgpu::naga;

fn validate(name: &str, source: &str) -> naga::Module {
    let module = naga::front::wgsl::parse_str(source)
        .unwrap_or_else(|e| panic!("{name}: parse error\n{}", e.emit_to_string(source)));
    naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::empty(),
    )
    .validate(&module)
    .unwrap_or_else(|e| panic!("{name}: validation error\n{}", e.emit_to_string(source)));
    module
}

#[test]
fn every_kernel_validates_after_expansion() {
    for (name, _) in KERNELS {
        let source = kernel_source(name).expect("expands");
        let module = validate(name, &source);
        assert!(!module.entry_points.is_empty(), "{name} has no entry point");
        for ep in &module.entry_points {
            assert_eq!(ep.stage, naga::ShaderStage::Compute, "{name}::{}", ep.name);
            assert_eq!(ep.workgroup_size, [256, 1, 1], "{name}::{}", ep.name);
        }
    }
}

#[test]
fn every_shared_module_validates_on_its_own() {
    for (name, source) in SHARED {
        // each shared module imports what it uses (rng: layout).
        validate(name, &expand(source).expect("expands"));
    }
}

#[test]
fn every_wgsl_file_is_listed() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("shaders");
    let mut files = Vec::new();
    for sub in [dir.clone(), dir.join("shared")] {
        for entry in std::fs::read_dir(&sub).expect("shaders dir") {
            let path = entry.expect("entry").path();
            if path.extension().is_some_and(|e| e == "wgsl") {
                files.push(path);
            }
        }
    }
    for path in &files {
        let stem = path.file_stem().and_then(|s| s.to_str()).expect("name");
        let listed = if path.parent() == Some(dir.as_path()) {
            KERNELS.iter().any(|(n, _)| *n == stem)
        } else {
            SHARED.iter().any(|(n, _)| *n == stem)
        };
        assert!(
            listed,
            "{} is not listed in backend::gpu::shaders",
            path.display()
        );
    }
    assert_eq!(files.len(), KERNELS.len() + SHARED.len());
}

#[test]
fn the_validator_rejects_broken_kernels() {
    // A validation-stage error (f64 needs a capability this device lacks)
    // and a parse-stage error (a reserved word, the mistake met while
    // writing rng.wgsl) must both be caught, or the tests above prove
    // nothing. (naga 30 does not check that barriers sit in uniform control
    // flow, so the kernels keep every barrier after a workgroup-uniform early
    // return and in loops with uniform bounds, by construction.)
    let f64_kernel = "fn f(x: f64) -> f64 { return x * 2.0lf; }";
    let module = naga::front::wgsl::parse_str(f64_kernel).expect("parses");
    let result = naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::empty(),
    )
    .validate(&module);
    assert!(result.is_err(), "f64 accepted without the capability");
    assert!(naga::front::wgsl::parse_str("fn g(filter: u32) -> u32 { return filter; }").is_err());
}
