//! Running a batch: buffers and bind groups, one dispatch per chunk, the
//! read-back, widening to `f64`, and the undecided samples decided on the CPU.

use super::*;

/// The buffers of the `f64` polish of one batch: per-chunk parameters,
/// supports and weights; the batch's `f64` points (and, for averages, its
/// weights); the `f64` output and its staging buffer.
pub(super) struct PolishIo {
    params: wgpu::Buffer,
    items: wgpu::Buffer,
    weights: wgpu::Buffer,
    out: wgpu::Buffer,
    staging: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
    pipeline: wgpu::ComputePipeline,
}

/// What one chunk's polish uploads: the supports, and for curves the
/// weights (averages upload theirs once).
pub(super) struct PolishChunk {
    items: Vec<GpuPolishItem>,
    weights: Option<Vec<f64>>,
    tolerance: f64,
}

impl GpuEngine {
    /// The polish kernel, or the error saying why `F64` is impossible here.
    pub(super) fn polish_kernel(&self) -> Result<&Kernel> {
        self.polish.as_ref().ok_or_else(|| {
            Error::Gpu(format!(
                "precision f64 needs SHADER_F64, which the adapter {} lacks; use precision f32 \
                 or the CPU engine",
                self.info.name
            ))
        })
    }

    /// Chunk limits for `F64` with `stride` weights per sample: the polish's
    /// per-sample buffers must fit one binding too.
    pub(super) fn polish_limits(&self, stride: usize) -> ChunkLimits {
        let mut l = self.chunk_limits;
        let per_sample = (8 * stride).max(32) as u64;
        l.max_chunk_samples = l.max_chunk_samples.min(l.max_input_bytes / per_sample);
        l
    }

    /// The polish's buffers for chunks of up to `max_count` samples with
    /// `stride` weights each (`weights`: the batch's, uploaded once, or
    /// `None` for per-chunk weights), over the batch's `f64` `points`.
    pub(super) fn polish_io(
        &self,
        io: &Io,
        max_count: usize,
        stride: usize,
        points: &[[f64; 4]],
        weights: Option<&[f64]>,
    ) -> Result<PolishIo> {
        let kernel = self.polish_kernel()?;
        let storage = |label: &str, size: usize, extra: wgpu::BufferUsages| {
            self.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: size.max(32) as u64,
                usage: wgpu::BufferUsages::STORAGE | extra,
                mapped_at_creation: false,
            })
        };
        let points = self.input("f64 points", bytemuck::cast_slice(points))?;
        let weights = match weights {
            Some(w) => self.input("f64 weights", bytemuck::cast_slice(w))?,
            None => storage(
                "sphspline f64 weights",
                max_count * stride * 8,
                wgpu::BufferUsages::COPY_DST,
            ),
        };
        let items = storage(
            "sphspline polish supports",
            max_count * std::mem::size_of::<GpuPolishItem>(),
            wgpu::BufferUsages::COPY_DST,
        );
        let out = storage(
            "sphspline f64 output",
            max_count * 32,
            wgpu::BufferUsages::COPY_SRC,
        );
        let staging = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("sphspline f64 staging"),
            size: (max_count * 32).max(32) as u64,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let params = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("sphspline polish params"),
            size: std::mem::size_of::<GpuPolishParams>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let entries = [
            (0, &params),
            (1, &items),
            (2, &points),
            (3, &weights),
            (4, &io.output),
            (5, &out),
        ]
        .map(|(binding, b)| wgpu::BindGroupEntry {
            binding,
            resource: b.as_entire_binding(),
        });
        let bind_group = self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("sphspline polish bind group"),
            layout: &kernel.layout,
            entries: &entries,
        });
        let pipeline = self.pipeline(kernel, GpuEngine::variant(Algorithm::A2, 0))?;
        Ok(PolishIo {
            params,
            items,
            weights,
            out,
            staging,
            bind_group,
            pipeline,
        })
    }

    /// A storage buffer holding `data`, after checking it fits one binding.
    /// An empty array gets one zeroed element of the largest input struct
    /// (32 bytes): a binding must hold at least one element.
    pub(super) fn input(&self, name: &str, data: &[u8]) -> Result<wgpu::Buffer> {
        check_input(name, data.len() as u64, &self.chunk_limits)?;
        let padded;
        let contents = if data.is_empty() {
            padded = [0u8; 32];
            &padded[..]
        } else {
            data
        };
        // create_buffer + write_buffer rather than create_buffer_init, which
        // panics when the device is lost; this way a lost device surfaces as
        // an error from the enclosing error scope.
        let buffer = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(&format!("sphspline {name}")),
            size: contents.len() as u64,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        self.queue.write_buffer(&buffer, 0, contents);
        Ok(buffer)
    }

    pub(super) fn io(&self, max_count: usize) -> Io {
        let bytes = (max_count * std::mem::size_of::<GpuSample>()) as u64;
        Io {
            output: self.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("sphspline output"),
                size: bytes,
                usage: wgpu::BufferUsages::STORAGE
                    | wgpu::BufferUsages::COPY_SRC
                    | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            }),
            staging: self.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("sphspline staging"),
                size: bytes,
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            }),
            params: self.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("sphspline chunk params"),
                size: std::mem::size_of::<GpuChunkParams>() as u64,
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            }),
            timestamps: self
                .device
                .features()
                .contains(wgpu::Features::TIMESTAMP_QUERY)
                .then(|| {
                    let set = self.device.create_query_set(&wgpu::QuerySetDescriptor {
                        label: Some("sphspline timestamps"),
                        ty: wgpu::QueryType::Timestamp,
                        count: 4,
                    });
                    let buffer = |label, usage| {
                        self.device.create_buffer(&wgpu::BufferDescriptor {
                            label: Some(label),
                            size: 32,
                            usage,
                            mapped_at_creation: false,
                        })
                    };
                    (
                        set,
                        buffer(
                            "sphspline timestamp resolve",
                            wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
                        ),
                        buffer(
                            "sphspline timestamp staging",
                            wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                        ),
                    )
                }),
        }
    }

    pub(super) fn bind_group(
        &self,
        kernel: &Kernel,
        name: &str,
        io: &Io,
        inputs: &[&wgpu::Buffer],
    ) -> wgpu::BindGroup {
        let mut entries = vec![wgpu::BindGroupEntry {
            binding: 0,
            resource: io.params.as_entire_binding(),
        }];
        for (b, buf) in inputs.iter().enumerate() {
            entries.push(wgpu::BindGroupEntry {
                binding: b as u32 + 1,
                resource: buf.as_entire_binding(),
            });
        }
        entries.push(wgpu::BindGroupEntry {
            binding: inputs.len() as u32 + 1,
            resource: io.output.as_entire_binding(),
        });
        self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some(&format!("sphspline {name} bind group")),
            layout: &kernel.layout,
            entries: &entries,
        })
    }

    /// Uploads with `upload` (buffers, bind group), waits until the device
    /// holds everything, and times it.
    pub(super) fn upload<T>(
        &self,
        what: &str,
        upload: impl FnOnce() -> Result<T>,
    ) -> Result<(T, Duration)> {
        let start = Instant::now();
        self.health_check()?;
        let scopes = Scopes::push(&self.device);
        let made = upload();
        scopes.pop(what)?;
        let made = made?;
        let index = self.queue.submit(std::iter::empty());
        self.wait(index, what)?;
        Ok((made, start.elapsed()))
    }

    /// Runs one chunk, maps its output and hands the raw samples to `finish`
    /// (read in place from the mapped staging buffer; the time `finish` takes
    /// counts as read-back).
    ///
    /// With `polish` (Precision::F64), the `f64` polish runs as a second
    /// pass of the same submission, and `finish` also gets its `f64` points.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn run_chunk<T>(
        &self,
        pipeline: &wgpu::ComputePipeline,
        bind_group: &wgpu::BindGroup,
        io: &Io,
        chunk: &Chunk,
        params: GpuChunkParams,
        polish: Option<(&PolishIo, PolishChunk)>,
        timings: &mut GpuTimings,
        finish: impl FnOnce(&[GpuSample], Option<&[[f64; 4]]>) -> Result<T>,
    ) -> Result<T> {
        let bytes = (chunk.count * std::mem::size_of::<GpuSample>()) as u64;
        let wide_bytes = (chunk.count * 32) as u64;
        let scopes = Scopes::push(&self.device);
        self.queue
            .write_buffer(&io.params, 0, bytemuck::bytes_of(&params));
        if let Some((p, data)) = &polish {
            let pp = GpuPolishParams {
                chunk_count: params.chunk_count,
                row_width: params.row_width,
                tolerance: data.tolerance,
            };
            self.queue
                .write_buffer(&p.params, 0, bytemuck::bytes_of(&pp));
            self.queue
                .write_buffer(&p.items, 0, bytemuck::cast_slice(&data.items));
            if let Some(w) = &data.weights {
                self.queue
                    .write_buffer(&p.weights, 0, bytemuck::cast_slice(w));
            }
        }
        if self.poison {
            self.queue
                .write_buffer(&io.output, 0, &vec![0xff; bytes as usize]);
        }
        let start = Instant::now();
        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("sphspline compute encoder"),
            });
        {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("sphspline compute pass"),
                timestamp_writes: io.timestamps.as_ref().map(|(set, _, _)| {
                    wgpu::ComputePassTimestampWrites {
                        query_set: set,
                        beginning_of_pass_write_index: Some(0),
                        end_of_pass_write_index: Some(1),
                    }
                }),
            });
            pass.set_pipeline(pipeline);
            pass.set_bind_group(0, bind_group, &[]);
            pass.dispatch_workgroups(chunk.dispatch_x, chunk.dispatch_y, 1);
        }
        if let Some((p, _)) = &polish {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("sphspline f64 polish pass"),
                timestamp_writes: io.timestamps.as_ref().map(|(set, _, _)| {
                    wgpu::ComputePassTimestampWrites {
                        query_set: set,
                        beginning_of_pass_write_index: Some(2),
                        end_of_pass_write_index: Some(3),
                    }
                }),
            });
            pass.set_pipeline(&p.pipeline);
            pass.set_bind_group(0, &p.bind_group, &[]);
            pass.dispatch_workgroups(chunk.dispatch_x, chunk.dispatch_y, 1);
        }
        let passes = if polish.is_some() { 4 } else { 2 };
        if let Some((set, resolve, staging)) = &io.timestamps {
            encoder.resolve_query_set(set, 0..passes, resolve, 0);
            encoder.copy_buffer_to_buffer(resolve, 0, staging, 0, 8 * passes as u64);
        }
        let index = self.queue.submit([encoder.finish()]);
        scopes.pop("dispatching a chunk")?;
        self.wait(index, "compute pass")?;
        timings.compute += start.elapsed();
        if let Some((_, _, staging)) = &io.timestamps {
            let device_time = self.read_timestamps(staging, passes)?;
            *timings.device_compute.get_or_insert(Duration::ZERO) += device_time;
        }

        let start = Instant::now();
        let scopes = Scopes::push(&self.device);
        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("sphspline readback encoder"),
            });
        encoder.copy_buffer_to_buffer(&io.output, 0, &io.staging, 0, bytes);
        if let Some((p, _)) = &polish {
            encoder.copy_buffer_to_buffer(&p.out, 0, &p.staging, 0, wide_bytes);
        }
        let index = self.queue.submit([encoder.finish()]);
        let slice = io.staging.slice(0..bytes);
        let wide_slice = polish.as_ref().map(|(p, _)| p.staging.slice(0..wide_bytes));
        let (tx, rx) = mpsc::channel();
        for sl in std::iter::once(&slice).chain(wide_slice.as_ref()) {
            let tx = tx.clone();
            sl.map_async(wgpu::MapMode::Read, move |r| {
                let _ = tx.send(r);
            });
        }
        scopes.pop("reading a chunk back")?;
        self.wait(index, "read-back")?;
        for _ in 0..1 + wide_slice.is_some() as usize {
            match rx.try_recv() {
                Ok(Ok(())) => {}
                Ok(Err(e)) => {
                    return Err(Error::Gpu(format!(
                        "mapping the staging buffer failed: {e}"
                    )))
                }
                Err(_) => {
                    return Err(Error::Gpu(
                        "mapping the staging buffer did not complete".into(),
                    ))
                }
            }
        }
        let done = {
            let view = slice
                .get_mapped_range()
                .map_err(|e| Error::Gpu(format!("reading the staging buffer: {e}")))?;
            let wide_view = match &wide_slice {
                Some(sl) => Some(
                    sl.get_mapped_range()
                        .map_err(|e| Error::Gpu(format!("reading the f64 staging buffer: {e}")))?,
                ),
                None => None,
            };
            let wide: Option<Vec<[f64; 4]>> =
                wide_view.as_ref().map(|v| bytemuck::pod_collect_to_vec(v));
            match bytemuck::try_cast_slice::<u8, GpuSample>(&view) {
                Ok(raw) => finish(raw, wide.as_deref()),
                // A mapping not aligned for GpuSample: copy first.
                Err(_) => finish(
                    &bytemuck::pod_collect_to_vec::<u8, GpuSample>(&view),
                    wide.as_deref(),
                ),
            }
        };
        io.staging.unmap();
        if let Some((p, _)) = &polish {
            p.staging.unmap();
        }
        timings.readback += start.elapsed();
        done
    }

    /// The time between timestamps 0 and 1 (and 2 and 3) in `staging`.
    fn read_timestamps(&self, staging: &wgpu::Buffer, passes: u32) -> Result<Duration> {
        let slice = staging.slice(0..8 * passes as u64);
        let (tx, rx) = mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        let index = self.queue.submit(std::iter::empty());
        self.wait(index, "reading timestamps")?;
        match rx.try_recv() {
            Ok(Ok(())) => {}
            _ => return Err(Error::Gpu("mapping the timestamps failed".into())),
        }
        let ticks: Vec<u64> = {
            let view = slice
                .get_mapped_range()
                .map_err(|e| Error::Gpu(format!("reading the timestamps: {e}")))?;
            bytemuck::pod_collect_to_vec(&view)
        };
        staging.unmap();
        let period = self.queue.get_timestamp_period() as f64;
        let ns: f64 = ticks
            .chunks(2)
            .map(|p| p[1].saturating_sub(p[0]) as f64 * period)
            .sum();
        Ok(Duration::from_nanos(ns as u64))
    }

    /// Widens a chunk's raw output to a [`BatchOutput`], re-evaluating on
    /// the CPU (`decide(index)`) every sample the kernel left undecided, and
    /// any with a non-finite point (a safety net; none is expected).
    pub(super) fn finish_chunk(
        raw: &[GpuSample],
        wide: Option<&[[f64; 4]]>,
        first: usize,
        decide: impl Fn(usize) -> ([f64; 4], Status, u32) + Sync,
    ) -> Result<BatchOutput> {
        // Widened in parts on all cores; each part lists its samples to
        // redo, and the first bad status code in order is the error.
        const PART: usize = 1 << 14;
        let mut out = BatchOutput::with_len(raw.len());
        let parts: Vec<Result<Vec<usize>>> = out
            .points
            .par_chunks_mut(PART)
            .zip(out.status.par_chunks_mut(PART))
            .zip(out.iterations.par_chunks_mut(PART))
            .zip(raw.par_chunks(PART))
            .enumerate()
            .map(|(part, (((points, status), iterations), raw))| {
                let mut redo = Vec::new();
                for (l, s) in raw.iter().enumerate() {
                    let j = part * PART + l;
                    // Precision::F64: converged samples carry the polished
                    // f64 point.
                    let point = match wide {
                        Some(w) if s.status == 0 => w[j],
                        _ => s.point.map(f64::from),
                    };
                    let finite = point.iter().all(|x| x.is_finite());
                    match s.status {
                        0 | 1 if finite => {
                            points[l] = point;
                            status[l] = if s.status == 0 {
                                Status::Converged
                            } else {
                                Status::NotConverged
                            };
                            iterations[l] = s.iterations;
                        }
                        0 | 1 | STATUS_UNDECIDED => redo.push(j),
                        code => {
                            return Err(Error::Gpu(format!(
                                "sample {}: the kernel left status code {code:#x}, which no \
                                 kernel writes (the output element was not written)",
                                first + j
                            )))
                        }
                    }
                }
                Ok(redo)
            })
            .collect();
        let mut redo = Vec::new();
        for part in parts {
            redo.extend(part?);
        }
        let decided: Vec<_> = redo.par_iter().map(|&j| decide(first + j)).collect();
        for (&j, (p, s, n)) in redo.iter().zip(decided) {
            out.points[j] = p;
            out.status[j] = s;
            out.iterations[j] = n;
        }
        out.cpu_decided = redo.into_iter().map(|j| first + j).collect();
        Ok(out)
    }

    /// Evaluates every sample of `batch` on the GPU. See
    /// [`GpuEngine::evaluate_curves_streaming`], on which it is built.
    pub fn evaluate_curves(&self, batch: &CurveBatch, params: &GpuParams) -> Result<BatchOutput> {
        let mut out = BatchOutput::default();
        self.stream_curves(batch, params, &mut |_, chunk| {
            if out.is_empty() {
                // The first (often the only) chunk is kept as it is.
                out = chunk;
                out.points.reserve(batch.len() - out.len());
                out.status.reserve(batch.len() - out.len());
                out.iterations.reserve(batch.len() - out.len());
            } else {
                out.points.extend_from_slice(&chunk.points);
                out.status.extend_from_slice(&chunk.status);
                out.iterations.extend_from_slice(&chunk.iterations);
                out.cpu_decided.extend_from_slice(&chunk.cpu_decided);
            }
            Ok(())
        })?;
        Ok(out)
    }

    /// Evaluates `batch` chunk by chunk, calling `sink(first, chunk)` for
    /// each chunk in order (`first` the output index of its first sample),
    /// so that a huge batch can go to a file with bounded memory. Returns
    /// where the time went.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for bad parameters or a curve of degree
    /// above [`MAX_GPU_DEGREE`]; [`Error::BatchTooLarge`] when an input array
    /// does not fit one storage binding; [`Error::Gpu`] for device failures
    /// (validation, out of memory, device lost, a wait past the timeout);
    /// any error of `sink`, which stops the evaluation.
    pub fn evaluate_curves_streaming(
        &self,
        batch: &CurveBatch,
        params: &GpuParams,
        sink: &mut dyn FnMut(usize, &BatchOutput) -> Result<()>,
    ) -> Result<GpuTimings> {
        self.stream_curves(batch, params, &mut |first, chunk| sink(first, &chunk))
    }

    /// [`GpuEngine::evaluate_curves_streaming`], handing each chunk over.
    pub(super) fn stream_curves(
        &self,
        batch: &CurveBatch,
        params: &GpuParams,
        sink: &mut dyn FnMut(usize, BatchOutput) -> Result<()>,
    ) -> Result<GpuTimings> {
        params.check()?;
        let mut timings = GpuTimings::default();
        let PreparedCurves {
            curves,
            knots,
            pairs,
        } = prepare_curves(batch)?;
        let f64 = params.precision == Precision::F64;
        if f64 {
            self.polish_kernel()?;
        }
        if batch.is_empty() {
            return Ok(timings);
        }
        let stride = batch
            .curves
            .iter()
            .map(|c| c.degree as usize + 1)
            .max()
            .unwrap_or(1);
        let limits = if f64 {
            self.polish_limits(stride)
        } else {
            self.chunk_limits
        };
        let chunks = plan_chunks(batch.len(), &limits)?;
        let max_count = chunks.iter().map(|c| c.count).max().unwrap_or(0);
        let ((io, bind_group, polish), upload) = self.upload("uploading a curve batch", || {
            let points: Vec<[f32; 4]> = batch.points.iter().map(|p| p.map(|x| x as f32)).collect();
            let blocks = even_blocks(&curves, &knots, batch.even_len());
            let inputs = [
                self.input("curves", bytemuck::cast_slice(&curves))?,
                self.input("control points", bytemuck::cast_slice(&points))?,
                self.input("knots", bytemuck::cast_slice(&knots))?,
                self.input("pairs", bytemuck::cast_slice(&pairs))?,
                self.input("even blocks", bytemuck::cast_slice(&blocks))?,
            ];
            let io = self.io(max_count);
            let bind_group = self.bind_group(&self.curve, "curve", &io, &inputs.each_ref());
            let polish = if f64 {
                Some(self.polish_io(&io, max_count, stride, &batch.points, None)?)
            } else {
                None
            };
            Ok((io, bind_group, polish))
        })?;
        // Every curve of one degree (the common case): the pipeline with that
        // degree compiled in.
        let degree = match batch.curves.first() {
            Some(c)
                if c.degree <= MAX_SPECIALISED_DEGREE
                    && batch.curves.iter().all(|d| d.degree == c.degree) =>
            {
                c.degree
            }
            _ => 0,
        };
        let pipeline = self.pipeline(&self.curve, Self::variant(params.algorithm, degree))?;
        timings.upload = upload;
        timings.chunks = chunks.len();
        let cpu_params = params.cpu();
        for chunk in &chunks {
            let uniform = GpuChunkParams {
                chunk_base: chunk.first as u32,
                chunk_count: chunk.count as u32,
                row_width: chunk.row_width(WORKGROUP_SIZE),
                even_total: batch.even_len() as u32,
                desc_count: batch.curves.len() as u32,
                max_iterations: params.max_iterations,
                tolerance: params.tolerance,
                flags: Self::flags(params.algorithm),
            };
            let polish_chunk = polish.as_ref().map(|p| {
                let (items, weights) =
                    curve_polish_items(batch, chunk.first..chunk.first + chunk.count, stride);
                (
                    p,
                    PolishChunk {
                        items,
                        weights: Some(weights),
                        tolerance: params.tolerance_f64,
                    },
                )
            });
            let out = self.run_chunk(
                &pipeline,
                &bind_group,
                &io,
                chunk,
                uniform,
                polish_chunk,
                &mut timings,
                |raw, wide| {
                    Self::finish_chunk(raw, wide, chunk.first, |i| {
                        cpu::evaluate_sample(batch, i, None, &cpu_params)
                    })
                },
            )?;
            sink(chunk.first, out)?;
        }
        Ok(timings)
    }

    /// Evaluates every average of `batch` on the GPU, one output per point
    /// set. Errors as for [`GpuEngine::evaluate_curves_streaming`].
    pub fn evaluate_averages(
        &self,
        batch: &AverageBatch,
        params: &GpuParams,
    ) -> Result<BatchOutput> {
        params.check()?;
        check_average_batch(batch)?;
        let f64 = params.precision == Precision::F64;
        if f64 {
            self.polish_kernel()?;
        }
        let mut out = BatchOutput::default();
        if batch.is_empty() {
            return Ok(out);
        }
        let limits = if f64 {
            self.polish_limits(1)
        } else {
            self.chunk_limits
        };
        let chunks = plan_chunks(batch.len(), &limits)?;
        let max_count = chunks.iter().map(|c| c.count).max().unwrap_or(0);
        let ((io, bind_group, polish), _) = self.upload("uploading an average batch", || {
            let points: Vec<[f32; 4]> = batch.points.iter().map(|p| p.map(|x| x as f32)).collect();
            let weights: Vec<f32> = batch.weights.iter().map(|&w| w as f32).collect();
            let inputs = [
                self.input("point sets", bytemuck::cast_slice(&batch.sets))?,
                self.input("points", bytemuck::cast_slice(&points))?,
                self.input("weights", bytemuck::cast_slice(&weights))?,
            ];
            let io = self.io(max_count);
            let bind_group = self.bind_group(&self.average, "average", &io, &inputs.each_ref());
            let polish = if f64 {
                Some(self.polish_io(&io, max_count, 1, &batch.points, Some(&batch.weights))?)
            } else {
                None
            };
            Ok((io, bind_group, polish))
        })?;
        let cpu_params = params.cpu();
        let mut timings = GpuTimings::default();
        let pipeline = self.pipeline(&self.average, Self::variant(params.algorithm, 0))?;
        for chunk in &chunks {
            let uniform = GpuChunkParams {
                chunk_base: chunk.first as u32,
                chunk_count: chunk.count as u32,
                row_width: chunk.row_width(WORKGROUP_SIZE),
                even_total: 0,
                desc_count: batch.sets.len() as u32,
                max_iterations: params.max_iterations,
                tolerance: params.tolerance,
                flags: Self::flags(params.algorithm),
            };
            let polish_chunk = polish.as_ref().map(|p| {
                let items = average_polish_items(batch, chunk.first..chunk.first + chunk.count);
                (
                    p,
                    PolishChunk {
                        items,
                        weights: None,
                        tolerance: params.tolerance_f64,
                    },
                )
            });
            let part = self.run_chunk(
                &pipeline,
                &bind_group,
                &io,
                chunk,
                uniform,
                polish_chunk,
                &mut timings,
                |raw, wide| {
                    Self::finish_chunk(raw, wide, chunk.first, |i| {
                        cpu::evaluate_average_set(batch, i, &cpu_params)
                    })
                },
            )?;
            out.points.extend_from_slice(&part.points);
            out.status.extend_from_slice(&part.status);
            out.iterations.extend_from_slice(&part.iterations);
            out.cpu_decided.extend_from_slice(&part.cpu_decided);
        }
        Ok(out)
    }
}
