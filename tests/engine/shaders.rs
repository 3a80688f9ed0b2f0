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
    use sphspline::batch::Status;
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

fn parse_f64(name: &str, source: &str) -> (naga::Module, naga::valid::ModuleInfo) {
    let module = parse(name, source);
    let info = Validator::new(ValidationFlags::all(), Capabilities::FLOAT64)
        .validate(&module)
        .unwrap_or_else(|e| {
            panic!(
                "{name} shader does not validate:\n{}",
                e.emit_to_string(source)
            )
        });
    (module, info)
}

/// The f64 polish module (Precision::F64) validates with the FLOAT64
/// capability, its structs have the sizes of their Rust twins, and it uses
/// no built-in transcendental either.
#[test]
fn f64_shaders_validate_and_match_rust() {
    use naga::MathFunction as M;
    let allowed = [M::Abs, M::Min, M::Max, M::Clamp, M::Dot, M::Sqrt, M::Fma];
    for (name, source, entry) in gpu::f64_shader_sources() {
        let (module, _) = parse_f64(name, source);
        let ep = module
            .entry_points
            .iter()
            .find(|e| e.name == entry)
            .unwrap_or_else(|| panic!("{name} shader has no entry point {entry}"));
        assert_eq!(ep.workgroup_size, [gpu::WORKGROUP_SIZE, 1, 1]);
        let mut layouter = naga::proc::Layouter::default();
        layouter.update(module.to_ctx()).expect("layout");
        for (wgsl, rust_size) in gpu::polish_struct_sizes() {
            let (handle, _) = module
                .types
                .iter()
                .find(|(_, t)| t.name.as_deref() == Some(wgsl))
                .unwrap_or_else(|| panic!("{name} shader: no struct {wgsl}"));
            assert_eq!(layouter[handle].size as usize, rust_size, "{name}: {wgsl}");
        }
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
                        "{name}, {:?}: built-in {fun:?}",
                        f.name
                    );
                }
            }
        }
    }
    parse_f64("math64", gpu::MATH64_SHADER);
}

/// Every constant that has a Rust twin has its value, in every module that
/// declares it: one place (the Rust constants) for each number.
#[test]
fn shared_constants_match_rust() {
    use naga::Literal::{F32, F64, U32};
    let checks: Vec<(&str, naga::Literal)> = vec![
        ("WORKGROUP_SIZE", U32(gpu::WORKGROUP_SIZE)),
        ("EVEN_BLOCK", U32(gpu::EVEN_BLOCK)),
        ("MAX_GPU_DEGREE", U32(gpu::MAX_GPU_DEGREE)),
        ("MAX_GPU_SET_POINTS", U32(gpu::MAX_GPU_SET_POINTS)),
        ("STATUS_UNDECIDED", U32(gpu::STATUS_UNDECIDED)),
        ("MIN_PIVOT", F32(gpu::MIN_PIVOT_F32)),
        ("HEMISPHERE_MARGIN", F32(gpu::HEMISPHERE_MARGIN)),
        ("F32_RESIDUAL_FLOOR", F32(gpu::F32_RESIDUAL_FLOOR)),
        (
            "NOISE_FLOOR_FACTOR",
            F32(sphspline::average::NOISE_FLOOR_FACTOR as f32),
        ),
        ("POLISH_MAX_STEPS", U32(gpu::POLISH_MAX_STEPS)),
        ("POLISH_MAX_STEP", F64(gpu::POLISH_MAX_STEP)),
        (
            "NEWTON_STEP_FACTOR_64",
            F64(sphspline::average::NEWTON_STEP_FACTOR),
        ),
        (
            "NOISE_FLOOR_FACTOR_64",
            F64(sphspline::average::NOISE_FLOOR_FACTOR),
        ),
    ];
    let modules: Vec<(&str, naga::Module)> = shader_sources()
        .into_iter()
        .map(|(n, s, _)| (n, parse(n, s)))
        .chain(
            gpu::f64_shader_sources()
                .into_iter()
                .map(|(n, s, _)| (n, parse_f64(n, s).0)),
        )
        .collect();
    for (name, want) in checks {
        let mut found = 0;
        for (m, module) in &modules {
            if module
                .constants
                .iter()
                .any(|(_, c)| c.name.as_deref() == Some(name))
            {
                assert_eq!(constant(module, name), want, "{m}: {name}");
                found += 1;
            }
        }
        assert!(found > 0, "no module declares {name}");
    }
}

/// The bind group layouts the engine builds (`gpu::kernel_bindings`) are
/// those naga reflects from each kernel's WGSL: every global with a binding
/// in group 0, its index, uniform or storage, read-only or read-write, and
/// a uniform at least as large as its WGSL struct.
#[test]
fn bind_group_layouts_match_the_shaders() {
    use gpu::BindingKind;
    let modules: Vec<(&str, naga::Module)> = shader_sources()
        .into_iter()
        .map(|(n, s, _)| (n, parse(n, s)))
        .chain(
            gpu::f64_shader_sources()
                .into_iter()
                .map(|(n, s, _)| (n, parse_f64(n, s).0)),
        )
        .collect();
    for (name, module) in &modules {
        let mut layouter = naga::proc::Layouter::default();
        layouter.update(module.to_ctx()).expect("layout");
        let mut reflected: Vec<(u32, BindingKind)> = module
            .global_variables
            .iter()
            .filter_map(|(_, g)| {
                let b = g.binding.as_ref()?;
                assert_eq!(b.group, 0, "{name}: {:?} is not in group 0", g.name);
                let kind = match g.space {
                    naga::AddressSpace::Uniform => BindingKind::Uniform(layouter[g.ty].size as u64),
                    naga::AddressSpace::Storage { access } => BindingKind::Storage {
                        read_only: !access.contains(naga::StorageAccess::STORE),
                    },
                    ref s => panic!("{name}: {:?} in {s:?}", g.name),
                };
                Some((b.binding, kind))
            })
            .collect();
        reflected.sort_by_key(|(b, _)| *b);
        let host = gpu::kernel_bindings(name);
        assert_eq!(reflected.len(), host.len(), "{name}: binding count");
        for ((b, wgsl), (i, rust)) in reflected.iter().zip(host.iter().enumerate()) {
            assert_eq!(*b as usize, i, "{name}: bindings are not 0..n");
            match (wgsl, rust) {
                (BindingKind::Uniform(w), BindingKind::Uniform(r)) => {
                    assert!(r >= w, "{name} binding {b}: uniform {r} < WGSL {w} bytes")
                }
                _ => assert_eq!(wgsl, rust, "{name} binding {b}"),
            }
        }
    }
}
