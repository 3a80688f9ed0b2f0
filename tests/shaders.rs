//! The WGSL kernels, checked without a GPU: every module parses and
//! validates with naga, the structs naga lays out have the sizes of their
//! Rust twins, the constants agree with Rust, and no built-in transcendental
//! function is used (see `shaders/math.wgsl` for why).

use naga::valid::{Capabilities, ValidationFlags, Validator};
use sphspline::gpu::{self, shader_sources, shader_struct_sizes};

fn parse(name: &str, source: &str) -> naga::Module {
    naga::front::wgsl::parse_str(source).unwrap_or_else(|e| {
        panic!(
            "{name} shader does not parse:\n{}",
            e.emit_to_string(source)
        )
    })
}

fn validate(name: &str, source: &str, module: &naga::Module) -> naga::valid::ModuleInfo {
    Validator::new(ValidationFlags::all(), Capabilities::empty())
        .validate(module)
        .unwrap_or_else(|e| {
            panic!(
                "{name} shader does not validate:\n{}",
                e.emit_to_string(source)
            )
        })
}

#[test]
fn shaders_parse_and_validate() {
    for (name, source, entry) in shader_sources() {
        let module = parse(name, source);
        validate(name, source, &module);
        let ep = module
            .entry_points
            .iter()
            .find(|e| e.name == entry)
            .unwrap_or_else(|| panic!("{name} shader has no entry point {entry}"));
        assert_eq!(ep.stage, naga::ShaderStage::Compute);
        assert_eq!(
            ep.workgroup_size,
            [gpu::WORKGROUP_SIZE, 1, 1],
            "{name}: workgroup size"
        );
    }
    let module = parse("math", gpu::MATH_SHADER);
    validate("math", gpu::MATH_SHADER, &module);
}

#[test]
fn shader_struct_sizes_match_rust() {
    for (name, source, _) in shader_sources() {
        let module = parse(name, source);
        let mut layouter = naga::proc::Layouter::default();
        layouter.update(module.to_ctx()).expect("layout");
        for (wgsl, rust_size) in shader_struct_sizes() {
            let (handle, _) = module
                .types
                .iter()
                .find(|(_, t)| t.name.as_deref() == Some(wgsl))
                .unwrap_or_else(|| panic!("{name} shader: no struct {wgsl}"));
            let size = layouter[handle].size as usize;
            assert_eq!(
                size, rust_size,
                "{name} shader: WGSL {wgsl} is {size} bytes, its Rust twin {rust_size}"
            );
        }
    }
}

fn constant(module: &naga::Module, name: &str) -> naga::Literal {
    let c = module
        .constants
        .iter()
        .find(|(_, c)| c.name.as_deref() == Some(name))
        .unwrap_or_else(|| panic!("no constant {name}"))
        .1;
    match module.global_expressions[c.init] {
        naga::Expression::Literal(l) => l,
        ref e => panic!("constant {name} is not a literal: {e:?}"),
    }
}

#[test]
fn shader_constants_match_rust() {
    let module = parse("curve", gpu::CURVE_SHADER);
    use naga::Literal::{F32, U32};
    use sphspline::Status;
    assert_eq!(
        constant(&module, "WORKGROUP_SIZE"),
        U32(gpu::WORKGROUP_SIZE)
    );
    assert_eq!(
        constant(&module, "MAX_GPU_DEGREE"),
        U32(gpu::MAX_GPU_DEGREE)
    );
    assert_eq!(
        constant(&module, "STATUS_CONVERGED"),
        U32(Status::Converged as u32)
    );
    assert_eq!(
        constant(&module, "STATUS_NOT_CONVERGED"),
        U32(Status::NotConverged as u32)
    );
    assert_eq!(
        constant(&module, "STATUS_ILL_POSED"),
        U32(Status::IllPosed as u32)
    );
    assert_eq!(
        constant(&module, "STATUS_UNDECIDED"),
        U32(gpu::STATUS_UNDECIDED)
    );
    assert_eq!(constant(&module, "FLAG_NEWTON"), U32(gpu::FLAG_NEWTON));
    assert_eq!(
        constant(&module, "NOISE_FLOOR_FACTOR"),
        F32(sphspline::average::NOISE_FLOOR_FACTOR as f32)
    );
    // The curve kernel's private arrays hold MAX_GPU_DEGREE + 1 basis weights
    // and 2 MAX_GPU_DEGREE knot differences.
    assert!(gpu::CURVE_SHADER.contains(&format!("array<f32, {}>", gpu::MAX_GPU_DEGREE + 1)));
    assert!(gpu::CURVE_SHADER.contains(&format!("array<f32, {}>", 2 * gpu::MAX_GPU_DEGREE)));
}

#[test]
fn shaders_use_no_builtin_transcendentals() {
    use naga::MathFunction as M;
    let allowed = [M::Abs, M::Min, M::Max, M::Clamp, M::Dot, M::Sqrt, M::Fma];
    for (name, source, _) in shader_sources() {
        let module = parse(name, source);
        let functions = module
            .functions
            .iter()
            .map(|(_, f)| f)
            .chain(module.entry_points.iter().map(|e| &e.function));
        for f in functions {
            for (_, e) in f.expressions.iter() {
                if let naga::Expression::Math { fun, .. } = e {
                    assert!(
                        allowed.contains(fun),
                        "{name} shader, function {:?}: built-in {fun:?} is not allowed",
                        f.name
                    );
                }
            }
        }
    }
}
