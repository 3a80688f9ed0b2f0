//! The kernels: WGSL assembled from `shaders/`, the bind group layouts, and
//! the pipelines compiled per [`Variant`] and cached.

use super::*;

/// The curve kernel, as compiled: `layout.wgsl`, `math.wgsl`, `sphere.wgsl`
/// and `curve.wgsl`, in that order. Entry point `curve_main`.
pub const CURVE_SHADER: &str = concat!(
    include_str!("../../shaders/layout.wgsl"),
    include_str!("../../shaders/math.wgsl"),
    include_str!("../../shaders/sphere.wgsl"),
    include_str!("../../shaders/curve.wgsl"),
);

/// The averages kernel, as compiled. Entry point `average_main`.
pub const AVERAGE_SHADER: &str = concat!(
    include_str!("../../shaders/layout.wgsl"),
    include_str!("../../shaders/math.wgsl"),
    include_str!("../../shaders/sphere.wgsl"),
    include_str!("../../shaders/average.wgsl"),
);

/// `layout.wgsl` and `math.wgsl` alone, for tests that call the polynomial
/// functions from their own entry point.
pub const MATH_SHADER: &str = concat!(
    include_str!("../../shaders/layout.wgsl"),
    include_str!("../../shaders/math.wgsl"),
);

/// The `f64` polish kernel (Precision::F64; needs `SHADER_F64`):
/// `layout.wgsl`, `math64.wgsl` and `polish.wgsl`. Entry point
/// `polish_main`.
pub const POLISH_SHADER: &str = concat!(
    include_str!("../../shaders/layout.wgsl"),
    include_str!("../../shaders/math64.wgsl"),
    include_str!("../../shaders/polish.wgsl"),
);

/// `layout.wgsl` and `math64.wgsl` alone, for the test of the `f64`
/// functions.
pub const MATH64_SHADER: &str = concat!(
    include_str!("../../shaders/layout.wgsl"),
    include_str!("../../shaders/math64.wgsl"),
);

/// The modules that need `SHADER_F64`: `(name, WGSL source, entry point)`.
pub fn f64_shader_sources() -> [(&'static str, &'static str, &'static str); 1] {
    [("polish", POLISH_SHADER, "polish_main")]
}

/// The complete `f32` shader modules: `(name, WGSL source, entry point)`.
pub fn shader_sources() -> [(&'static str, &'static str, &'static str); 2] {
    [
        ("curve", CURVE_SHADER, "curve_main"),
        ("average", AVERAGE_SHADER, "average_main"),
    ]
}

/// What one binding of group 0 holds, as the host lays it out. Checked
/// against naga's reflection of the WGSL in tests/shaders.rs
/// (`bind_group_layouts_match_the_shaders`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BindingKind {
    /// A uniform buffer of at least this many bytes.
    Uniform(u64),
    /// A storage buffer, read-only or read-write.
    Storage {
        /// `var<storage, read>` rather than `read_write`.
        read_only: bool,
    },
}

/// The group-0 bindings of each kernel, in binding order from 0: the one
/// description the bind group layouts are built from.
pub fn kernel_bindings(kernel: &str) -> &'static [BindingKind] {
    use BindingKind::*;
    const R: BindingKind = Storage { read_only: true };
    const W: BindingKind = Storage { read_only: false };
    const PARAMS: BindingKind = Uniform(std::mem::size_of::<GpuChunkParams>() as u64);
    const POLISH_PARAMS: BindingKind = Uniform(std::mem::size_of::<GpuPolishParams>() as u64);
    match kernel {
        // params, curves, points, knots, pairs, blocks, samples
        "curve" => &[PARAMS, R, R, R, R, R, W],
        // params, sets, points, weights, samples
        "average" => &[PARAMS, R, R, R, W],
        // params, items, points64, weights64, samples, out64
        "polish" => &[POLISH_PARAMS, R, R, R, W, W],
        _ => &[],
    }
}

/// The layout entries of `kernel`, from [`kernel_bindings`].
pub(super) fn layout_entries(kernel: &str) -> Vec<wgpu::BindGroupLayoutEntry> {
    kernel_bindings(kernel)
        .iter()
        .enumerate()
        .map(|(b, kind)| match *kind {
            BindingKind::Uniform(size) => uniform_entry_sized(b as u32, size),
            BindingKind::Storage { read_only } => storage_entry(b as u32, read_only),
        })
        .collect()
}

pub(super) fn storage_entry(binding: u32, read_only: bool) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Storage { read_only },
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

pub(super) fn uniform_entry_sized(binding: u32, size: u64) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Uniform,
            has_dynamic_offset: false,
            min_binding_size: wgpu::BufferSize::new(size),
        },
        count: None,
    }
}

impl GpuEngine {
    pub(super) fn kernel(
        device: &wgpu::Device,
        name: &'static str,
        source: &str,
        entry: &'static str,
        entries: &[wgpu::BindGroupLayoutEntry],
    ) -> Kernel {
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some(&format!("sphspline {name} shader")),
            source: wgpu::ShaderSource::Wgsl(source.into()),
        });
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some(&format!("sphspline {name} bind group layout")),
            entries,
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some(&format!("sphspline {name} pipeline layout")),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        Kernel {
            name,
            entry,
            module,
            layout,
            pipeline_layout,
            pipelines: Mutex::new(Vec::new()),
        }
    }

    /// The pipeline of `kernel` for `variant`, compiled on first use.
    pub(super) fn pipeline(
        &self,
        kernel: &Kernel,
        variant: Variant,
    ) -> Result<wgpu::ComputePipeline> {
        let mut cache = kernel
            .pipelines
            .lock()
            .map_err(|_| Error::Gpu("the pipeline cache is poisoned".into()))?;
        if let Some((_, p)) = cache.iter().find(|(v, _)| *v == variant) {
            return Ok(p.clone());
        }
        let scopes = Scopes::push(&self.device);
        let mut constants = vec![];
        if kernel.name != "polish" {
            constants.push(("NEWTON", if variant.newton { 1.0 } else { 0.0 }));
        }
        if kernel.name == "curve" {
            constants.push(("DEGREE", variant.degree as f64));
        }
        let pipeline = self
            .device
            .create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(&format!("sphspline {} pipeline", kernel.name)),
                layout: Some(&kernel.pipeline_layout),
                module: &kernel.module,
                entry_point: Some(kernel.entry),
                compilation_options: wgpu::PipelineCompilationOptions {
                    constants: &constants,
                    ..Default::default()
                },
                cache: None,
            });
        scopes.pop(&format!("creating the {} pipeline", kernel.name))?;
        self.health_check()?;
        cache.push((variant, pipeline.clone()));
        Ok(pipeline)
    }

    pub(super) fn variant(algorithm: Algorithm, degree: u32) -> Variant {
        Variant {
            newton: algorithm == Algorithm::A2,
            degree,
        }
    }

    pub(super) fn flags(algorithm: Algorithm) -> u32 {
        match algorithm {
            Algorithm::A1 => 0,
            Algorithm::A2 => FLAG_NEWTON,
        }
    }
}
