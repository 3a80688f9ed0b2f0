//! Running a batch: buffers and bind groups, one dispatch per chunk, the
//! read-back, widening to `f64`, and the undecided samples decided on the CPU.

use super::*;

impl GpuEngine {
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
    pub(super) fn upload<T>(&self, what: &str, upload: impl FnOnce() -> Result<T>) -> Result<(T, Duration)> {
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
    #[allow(clippy::too_many_arguments)]
    pub(super) fn run_chunk<T>(
        &self,
        pipeline: &wgpu::ComputePipeline,
        bind_group: &wgpu::BindGroup,
        io: &Io,
        chunk: &Chunk,
        params: GpuChunkParams,
        timings: &mut GpuTimings,
        finish: impl FnOnce(&[GpuSample]) -> Result<T>,
    ) -> Result<T> {
        let bytes = (chunk.count * std::mem::size_of::<GpuSample>()) as u64;
        let scopes = Scopes::push(&self.device);
        self.queue
            .write_buffer(&io.params, 0, bytemuck::bytes_of(&params));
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
                timestamp_writes: None,
            });
            pass.set_pipeline(pipeline);
            pass.set_bind_group(0, bind_group, &[]);
            pass.dispatch_workgroups(chunk.dispatch_x, chunk.dispatch_y, 1);
        }
        let index = self.queue.submit([encoder.finish()]);
        scopes.pop("dispatching a chunk")?;
        self.wait(index, "compute pass")?;
        timings.compute += start.elapsed();

        let start = Instant::now();
        let scopes = Scopes::push(&self.device);
        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("sphspline readback encoder"),
            });
        encoder.copy_buffer_to_buffer(&io.output, 0, &io.staging, 0, bytes);
        let index = self.queue.submit([encoder.finish()]);
        let slice = io.staging.slice(0..bytes);
        let (tx, rx) = mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        scopes.pop("reading a chunk back")?;
        self.wait(index, "read-back")?;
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
        let done = {
            let view = slice
                .get_mapped_range()
                .map_err(|e| Error::Gpu(format!("reading the staging buffer: {e}")))?;
            match bytemuck::try_cast_slice::<u8, GpuSample>(&view) {
                Ok(raw) => finish(raw),
                // A mapping not aligned for GpuSample: copy first.
                Err(_) => finish(&bytemuck::pod_collect_to_vec::<u8, GpuSample>(&view)),
            }
        };
        io.staging.unmap();
        timings.readback += start.elapsed();
        done
    }

    /// Widens a chunk's raw output to a [`BatchOutput`], re-evaluating on
    /// the CPU (`decide(index)`) every sample the kernel left undecided, and
    /// any with a non-finite point (a safety net; none is expected).
    pub(super) fn finish_chunk(
        raw: &[GpuSample],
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
                    let finite = s.point.iter().all(|x| x.is_finite());
                    match s.status {
                        0 | 1 if finite => {
                            points[l] = s.point.map(f64::from);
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
        let (curves, knots) = prepare_curves(batch)?;
        if batch.is_empty() {
            return Ok(timings);
        }
        let chunks = plan_chunks(batch.len(), &self.chunk_limits)?;
        let max_count = chunks.iter().map(|c| c.count).max().unwrap_or(0);
        let ((io, bind_group), upload) = self.upload("uploading a curve batch", || {
            let points: Vec<[f32; 4]> = batch.points.iter().map(|p| p.map(|x| x as f32)).collect();
            let pairs: Vec<GpuSamplePair> = batch
                .pairs
                .iter()
                .map(|p| {
                    let (t_hi, t_lo) = prepare::split(p.t);
                    GpuSamplePair {
                        curve: p.curve,
                        t_hi,
                        t_lo,
                    }
                })
                .collect();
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
            Ok((io, bind_group))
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
        let pipeline = self.pipeline(&self.curve, self.variant(degree))?;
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
                flags: self.flags(),
            };
            let out = self.run_chunk(
                &pipeline,
                &bind_group,
                &io,
                chunk,
                uniform,
                &mut timings,
                |raw| {
                    Self::finish_chunk(raw, chunk.first, |i| {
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
        let mut out = BatchOutput::default();
        if batch.is_empty() {
            return Ok(out);
        }
        let chunks = plan_chunks(batch.len(), &self.chunk_limits)?;
        let max_count = chunks.iter().map(|c| c.count).max().unwrap_or(0);
        let ((io, bind_group), _) = self.upload("uploading an average batch", || {
            let points: Vec<[f32; 4]> = batch.points.iter().map(|p| p.map(|x| x as f32)).collect();
            let weights: Vec<f32> = batch.weights.iter().map(|&w| w as f32).collect();
            let inputs = [
                self.input("point sets", bytemuck::cast_slice(&batch.sets))?,
                self.input("points", bytemuck::cast_slice(&points))?,
                self.input("weights", bytemuck::cast_slice(&weights))?,
            ];
            let io = self.io(max_count);
            let bind_group = self.bind_group(&self.average, "average", &io, &inputs.each_ref());
            Ok((io, bind_group))
        })?;
        let cpu_params = params.cpu();
        let mut timings = GpuTimings::default();
        let pipeline = self.pipeline(&self.average, self.variant(0))?;
        for chunk in &chunks {
            let uniform = GpuChunkParams {
                chunk_base: chunk.first as u32,
                chunk_count: chunk.count as u32,
                row_width: chunk.row_width(WORKGROUP_SIZE),
                even_total: 0,
                desc_count: batch.sets.len() as u32,
                max_iterations: params.max_iterations,
                tolerance: params.tolerance,
                flags: self.flags(),
            };
            let part = self.run_chunk(
                &pipeline,
                &bind_group,
                &io,
                chunk,
                uniform,
                &mut timings,
                |raw| {
                    Self::finish_chunk(raw, chunk.first, |i| {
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
