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

/// The complete shader modules: `(name, WGSL source, entry point)`.
pub fn shader_sources() -> [(&'static str, &'static str, &'static str); 2] {
    [
        ("curve", CURVE_SHADER, "curve_main"),
        ("average", AVERAGE_SHADER, "average_main"),
    ]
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

pub(super) fn uniform_entry(binding: u32) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Uniform,
            has_dynamic_offset: false,
            min_binding_size: wgpu::BufferSize::new(std::mem::size_of::<GpuChunkParams>() as u64),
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
    pub(super) fn pipeline(&self, kernel: &Kernel, variant: Variant) -> Result<wgpu::ComputePipeline> {
        let mut cache = kernel
            .pipelines
            .lock()
            .map_err(|_| Error::Gpu("the pipeline cache is poisoned".into()))?;
        if let Some((_, p)) = cache.iter().find(|(v, _)| *v == variant) {
            return Ok(p.clone());
        }
        let scopes = Scopes::push(&self.device);
        let mut constants = vec![("NEWTON", if variant.newton { 1.0 } else { 0.0 })];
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

    pub(super) fn variant(&self, degree: u32) -> Variant {
        Variant {
            newton: self.algorithm == Algorithm::A2,
            degree,
        }
    }

    pub(super) fn flags(&self) -> u32 {
        match self.algorithm {
            Algorithm::A1 => 0,
            Algorithm::A2 => FLAG_NEWTON,
        }
    }
}
