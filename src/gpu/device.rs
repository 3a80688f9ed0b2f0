//! Adapter choice and the device: opening one (or taking the caller's),
//! its error scopes and health, and the engine's settings.

use super::*;

/// Window-system instance extensions the compute engine leaves out: it
/// never presents, and enabling them has a cost on Mesa. Mesa's implicit
/// `VK_LAYER_MESA_device_select` layer (installed with every Mesa Vulkan
/// driver, lavapipe included) sees `VK_KHR_wayland_surface` among the
/// instance's extensions and, to rank the devices by the compositor's,
/// calls `wl_display_connect(NULL)` in `vkEnumeratePhysicalDevices`; without
/// `XDG_RUNTIME_DIR` (a server, a container, CI) libwayland-client then
/// prints `error: XDG_RUNTIME_DIR is invalid or not set in the environment.`
/// on standard error, once per enumeration (twice per instance). The xcb
/// extension makes the layer open an X connection likewise.
#[cfg(all(unix, not(target_vendor = "apple"), not(target_os = "android")))]
const WINDOW_SYSTEM_EXTENSIONS: [&std::ffi::CStr; 3] = [
    c"VK_KHR_wayland_surface",
    c"VK_KHR_xcb_surface",
    c"VK_KHR_xlib_surface",
];

/// A wgpu instance for computing, as the engine opens its own: on Linux and the BSDs a Vulkan instance
/// without the window-system extensions (`WINDOW_SYSTEM_EXTENSIONS`: no
/// display server is contacted, nothing is printed), elsewhere wgpu's
/// default instance (options from the `WGPU_*` environment variables).
pub fn compute_instance() -> wgpu::Instance {
    let desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
    #[cfg(all(unix, not(target_vendor = "apple"), not(target_os = "android")))]
    if desc.backends.contains(wgpu::Backends::VULKAN) {
        if let Some(instance) = vulkan_compute_instance(&desc) {
            return instance;
        }
    }
    wgpu::Instance::new(desc)
}

#[cfg(all(unix, not(target_vendor = "apple"), not(target_os = "android")))]
#[allow(unsafe_code)]
fn vulkan_compute_instance(desc: &wgpu::InstanceDescriptor) -> Option<wgpu::Instance> {
    use wgpu::hal;
    let hal_desc = hal::InstanceDescriptor {
        name: "sphspline",
        flags: desc.flags,
        memory_budget_thresholds: desc.memory_budget_thresholds,
        backend_options: desc.backend_options.clone(),
        telemetry: None,
        display: None,
    };
    let callback = Box::new(|args: hal::vulkan::CreateInstanceCallbackArgs| {
        args.extensions
            .retain(|e| !WINDOW_SYSTEM_EXTENSIONS.contains(e));
    });
    // SAFETY: `init_with_callback` has no preconditions of its own beyond a
    // valid descriptor; the callback only removes WSI extensions, which wgpu
    // needs only to create surfaces (`create_surface_from_*` check for them
    // and fail cleanly), and this instance is never asked for a surface.
    // `from_hal` takes ownership of a valid Vulkan instance, as required.
    let hal_instance =
        unsafe { hal::vulkan::Instance::init_with_callback(&hal_desc, Some(callback)) }.ok()?;
    Some(unsafe { wgpu::Instance::from_hal::<hal::api::Vulkan>(hal_instance) })
}

/// Every adapter wgpu can see through the engine's compute-only instance
/// (no window-system extensions, so nothing contacts a display server), for
/// an `info` command: names, features and limits.
///
/// ```
/// // Lists what `SPHSPLINE_ADAPTER` can pick from (possibly nothing).
/// for adapter in sphspline::enumerate_adapters() {
///     let info = adapter.get_info();
///     println!("{} ({:?}, {:?})", info.name, info.device_type, info.backend);
///     // Each is one `SPHSPLINE_ADAPTER` can name: a compute-capable one.
///     assert!(!info.name.is_empty());
///     assert!(adapter.get_downlevel_capabilities().flags.contains(
///         sphspline::wgpu::DownlevelFlags::COMPUTE_SHADERS
///     ));
/// }
/// ```
pub fn enumerate_adapters() -> Vec<wgpu::Adapter> {
    pollster::block_on(compute_instance().enumerate_adapters(wgpu::Backends::all()))
}

/// The first adapter whose name contains `want` (case-insensitive), or an
/// [`Error::NoAdapter`] listing the adapters there are.
pub(super) fn adapter_named(instance: &wgpu::Instance, want: &str) -> Result<wgpu::Adapter> {
    let adapters = pollster::block_on(instance.enumerate_adapters(wgpu::Backends::all()));
    let needle = want.trim().to_lowercase();
    let names: Vec<String> = adapters.iter().map(|a| a.get_info().name).collect();
    adapters
        .into_iter()
        .find(|a| a.get_info().name.to_lowercase().contains(&needle))
        .ok_or_else(|| {
            Error::NoAdapter(format!(
                "no adapter name contains {want:?}; adapters found: {names:?}"
            ))
        })
}

pub(super) fn pick_adapter(instance: &wgpu::Instance) -> Result<wgpu::Adapter> {
    if let Some(want) = std::env::var(ADAPTER_ENV)
        .ok()
        .filter(|s| !s.trim().is_empty())
    {
        return adapter_named(instance, &want).map_err(|e| match e {
            Error::NoAdapter(why) => Error::NoAdapter(format!("{ADAPTER_ENV}: {why}")),
            e => e,
        });
    }
    let mut options = wgpu::RequestAdapterOptions {
        power_preference: wgpu::PowerPreference::HighPerformance,
        force_fallback_adapter: false,
        ..Default::default()
    };
    match pollster::block_on(instance.request_adapter(&options)) {
        Ok(a) => Ok(a),
        Err(first) => {
            // wgpu already ranks software adapters last; ask for one
            // explicitly in case the request above filtered them out.
            options.force_fallback_adapter = true;
            pollster::block_on(instance.request_adapter(&options)).map_err(|fallback| {
                Error::NoAdapter(format!("{first}; software fallback: {fallback}"))
            })
        }
    }
}

/// Error scopes around a group of device calls: validation, out-of-memory and
/// internal errors become [`Error::Gpu`] values instead of panics in the
/// uncaptured-error handler.
pub(super) struct Scopes {
    // Popped in reverse order of pushing.
    internal: wgpu::ErrorScopeGuard,
    memory: wgpu::ErrorScopeGuard,
    validation: wgpu::ErrorScopeGuard,
}

impl Scopes {
    pub(super) fn push(device: &wgpu::Device) -> Scopes {
        let validation = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let memory = device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let internal = device.push_error_scope(wgpu::ErrorFilter::Internal);
        Scopes {
            internal,
            memory,
            validation,
        }
    }

    pub(super) fn pop(self, what: &str) -> Result<()> {
        let internal = pollster::block_on(self.internal.pop());
        let memory = pollster::block_on(self.memory.pop());
        let validation = pollster::block_on(self.validation.pop());
        match validation.or(memory).or(internal) {
            None => Ok(()),
            Some(e) => Err(Error::Gpu(format!("{what}: {e}"))),
        }
    }
}

impl GpuEngine {
    /// Creates the engine on the best adapter: a high-performance GPU if
    /// there is one, else any adapter, software ones (lavapipe, WARP)
    /// included. [`ADAPTER_ENV`] (`SPHSPLINE_ADAPTER`) picks an adapter by a
    /// substring of its name instead.
    ///
    /// # Errors
    /// [`Error::NoAdapter`] when no adapter is found (never a panic);
    /// [`Error::Gpu`] when the device or the pipelines cannot be created.
    pub fn new() -> Result<GpuEngine> {
        let instance = compute_instance();
        let adapter = pick_adapter(&instance)?;
        Self::with_adapter(instance, adapter)
    }

    /// Creates the engine on the first adapter whose name contains `name`
    /// (case-insensitive; see [`enumerate_adapters`]), ignoring
    /// [`ADAPTER_ENV`].
    ///
    /// # Errors
    /// [`Error::NoAdapter`] listing the adapters found when none matches;
    /// [`Error::Gpu`] as for [`GpuEngine::new`].
    pub fn with_adapter_name(name: &str) -> Result<GpuEngine> {
        let instance = compute_instance();
        let adapter = adapter_named(&instance, name)?;
        Self::with_adapter(instance, adapter)
    }

    pub(super) fn with_adapter(
        instance: wgpu::Instance,
        adapter: wgpu::Adapter,
    ) -> Result<GpuEngine> {
        let info = adapter.get_info();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("sphspline device"),
            // f64 for Precision::F64, timestamps for compute-only timings,
            // where the adapter has them.
            required_features: adapter.features()
                & (wgpu::Features::SHADER_F64 | wgpu::Features::TIMESTAMP_QUERY),
            // Ask for everything the adapter offers: bigger bindings mean
            // bigger batches and fewer chunks.
            required_limits: adapter.limits(),
            memory_hints: wgpu::MemoryHints::Performance,
            ..Default::default()
        }))
        .map_err(|e| Error::Gpu(format!("cannot open a device on {}: {e}", info.name)))?;
        let health = Arc::new(Health::default());
        let h = Arc::clone(&health);
        device.set_device_lost_callback(move |reason, message| {
            if let Ok(mut lost) = h.lost.lock() {
                *lost = Some(format!("{reason:?}: {message}"));
            }
        });
        let h = Arc::clone(&health);
        // Errors outside our scopes are recorded, not panicked on (wgpu's
        // default handler panics).
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            if let Ok(mut list) = h.uncaptured.lock() {
                list.push(e.to_string());
            }
        }));
        Self::build(Some((instance, adapter)), info, device, queue, health)
    }

    /// Creates the engine on a device the application already has (the
    /// shaders and pipelines are built on it; nothing else is changed): a
    /// renderer or game engine shares its device instead of opening a second
    /// one. The device's lost and uncaptured-error callbacks stay the
    /// application's; this engine sees errors through its own error scopes.
    ///
    /// # Errors
    /// [`Error::Gpu`] when the pipelines cannot be created on `device`.
    pub fn from_device(device: wgpu::Device, queue: wgpu::Queue) -> Result<GpuEngine> {
        let info = device.adapter_info();
        Self::build(None, info, device, queue, Arc::new(Health::default()))
    }

    pub(super) fn build(
        owned: Option<(wgpu::Instance, wgpu::Adapter)>,
        info: wgpu::AdapterInfo,
        device: wgpu::Device,
        queue: wgpu::Queue,
        health: Arc<Health>,
    ) -> Result<GpuEngine> {
        let scopes = Scopes::push(&device);
        let curve = Self::kernel(
            &device,
            "curve",
            CURVE_SHADER,
            "curve_main",
            &layout_entries("curve"),
        );
        let average = Self::kernel(
            &device,
            "average",
            AVERAGE_SHADER,
            "average_main",
            &layout_entries("average"),
        );
        let polish = device
            .features()
            .contains(wgpu::Features::SHADER_F64)
            .then(|| {
                Self::kernel(
                    &device,
                    "polish",
                    POLISH_SHADER,
                    "polish_main",
                    &layout_entries("polish"),
                )
            });
        scopes.pop("creating the compute pipelines")?;

        let limits = device.limits();
        let chunk_limits = ChunkLimits::from_device(
            limits.max_storage_buffer_binding_size,
            limits.max_buffer_size,
            limits.max_compute_workgroups_per_dimension,
            WORKGROUP_SIZE,
            std::mem::size_of::<GpuSample>() as u64,
        );
        let engine = GpuEngine {
            _owned: owned,
            info,
            device,
            queue,
            curve,
            average,
            polish,
            chunk_limits,
            poison: false,
            timeout: DEFAULT_TIMEOUT,
            health,
        };
        // Compile the default pipelines now, so that a broken shader or
        // device shows up when the engine is made.
        engine.pipeline(&engine.curve, GpuEngine::variant(Algorithm::A2, 0))?;
        engine.pipeline(&engine.average, GpuEngine::variant(Algorithm::A2, 0))?;
        if let Some(polish) = &engine.polish {
            engine.pipeline(polish, GpuEngine::variant(Algorithm::A2, 0))?;
        }
        engine.health_check()?;
        Ok(engine)
    }

    /// The adapter in use.
    pub fn adapter_info(&self) -> &wgpu::AdapterInfo {
        &self.info
    }

    /// The device's limits (as granted: everything the adapter offers).
    pub fn limits(&self) -> wgpu::Limits {
        self.device.limits()
    }

    /// Whether the engine can answer in [`Precision::F64`] (the device has
    /// `SHADER_F64`).
    pub fn supports_f64(&self) -> bool {
        self.polish.is_some()
    }

    /// The device's features.
    pub fn features(&self) -> wgpu::Features {
        self.device.features()
    }

    /// The limits chunk plans follow (by default derived from the device).
    pub fn chunk_limits(&self) -> ChunkLimits {
        self.chunk_limits
    }

    /// Replaces the chunk limits, for example to test chunking with small
    /// batches. Limits above the device's own are clamped to them, and the
    /// workgroup size stays [`WORKGROUP_SIZE`] (it is compiled into the
    /// kernels).
    pub fn set_chunk_limits(&mut self, limits: ChunkLimits) {
        let device = self.device.limits();
        let max_bytes = device
            .max_storage_buffer_binding_size
            .min(device.max_buffer_size);
        let sample = std::mem::size_of::<GpuSample>() as u64;
        self.chunk_limits = ChunkLimits {
            max_chunk_samples: limits.max_chunk_samples.min(max_bytes / sample),
            max_workgroups_per_dimension: limits
                .max_workgroups_per_dimension
                .min(device.max_compute_workgroups_per_dimension),
            workgroup_size: WORKGROUP_SIZE,
            max_input_bytes: limits.max_input_bytes.min(max_bytes),
        };
    }

    /// Debugging aid: with `true`, every chunk's output buffer is filled with
    /// `0xFF` bytes before the dispatch, so that an element the kernel failed
    /// to write shows up as an invalid status code (an [`Error::Gpu`]) instead
    /// of stale data.
    pub fn set_poison_output(&mut self, poison: bool) {
        self.poison = poison;
    }

    /// Bounds each wait for the device (default [`DEFAULT_TIMEOUT`]); a wait
    /// that runs out is an [`Error::Gpu`].
    pub fn set_timeout(&mut self, timeout: Duration) {
        self.timeout = timeout;
    }

    /// The device, for tests that run their own kernels (for example on
    /// [`MATH_SHADER`]).
    #[doc(hidden)]
    pub fn device(&self) -> &wgpu::Device {
        &self.device
    }

    /// The queue of [`GpuEngine::device`].
    #[doc(hidden)]
    pub fn queue(&self) -> &wgpu::Queue {
        &self.queue
    }

    pub(super) fn health_check(&self) -> Result<()> {
        if let Some(reason) = self.health.lost.lock().ok().and_then(|l| l.clone()) {
            return Err(Error::Gpu(format!("device lost ({reason})")));
        }
        if let Ok(mut list) = self.health.uncaptured.lock() {
            if !list.is_empty() {
                let all = std::mem::take(&mut *list).join("; ");
                return Err(Error::Gpu(all));
            }
        }
        Ok(())
    }

    pub(super) fn wait(&self, index: wgpu::SubmissionIndex, what: &str) -> Result<()> {
        let r = self.device.poll(wgpu::PollType::Wait {
            submission_index: Some(index),
            timeout: Some(self.timeout),
        });
        self.health_check()?;
        match r {
            Ok(_) => Ok(()),
            Err(wgpu::PollError::Timeout) => Err(Error::Gpu(format!(
                "{what}: the device did not finish within {:?}",
                self.timeout
            ))),
            Err(e) => Err(Error::Gpu(format!("{what}: {e}"))),
        }
    }
}
