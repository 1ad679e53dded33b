//! The GPU side: device, atlas, pipelines, and the one-submission render of a batch.

use std::borrow::Cow;
use std::num::NonZeroU64;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use bytemuck::{Pod, Zeroable};
use dirl_sim::Track;
use wgpu::util::DeviceExt;

use crate::batch::ViewLook;
use crate::scene::{self, Appearance, Chunk, SceneMesh, Vertex};
use crate::view::{self, FOG_END, FOG_MAX, FOG_START};
use crate::{BACKEND_ENV, Camera, RenderConfig, RenderError, SOFTWARE_RENDER_PACKAGES};

const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
/// Largest image side we accept (px).
const MAX_SIDE: u32 = 4096;
/// Most views one renderer may be made for.
pub const MAX_VIEWS: usize = 65_536;
/// How long one batch may take on the device before we give up: `WAIT_SLICES` waits of
/// `WAIT_SLICE` each. Counting waits rather than wall time, a process stopped mid-wait (SIGSTOP,
/// Ctrl-Z, a debugger) uses up one wait however long it stays stopped.
const WAIT_SLICE: Duration = Duration::from_secs(1);
const WAIT_SLICES: u32 = 120;
/// Nominal eye height for the haze of the background ground (m).
const GROUND_EYE_HEIGHT: f32 = 1.2;

/// The per-view uniform block (see `View` in shader.wgsl).
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct ViewUniform {
    view_proj: [[f32; 4]; 4],
    eye: [f32; 4],
    fwd: [f32; 4],
    right: [f32; 4],
    up: [f32; 4],
    sky_top: [f32; 4],
    sky_horizon: [f32; 4],
    ground: [f32; 4],
    fog: [f32; 4],
    /// Visual randomisation (read by the `vs_mesh_vr` pipeline only): the colour multiplier
    /// of each surface class as RGBA8 (x2, so 128 is about 1), classes 0..6 in order.
    tint: [[u32; 4]; 2],
    /// The view's light: direction (xyz) and ambient (w).
    light: [f32; 4],
    /// The light baked into the vertex colours: direction (xyz) and ambient (w).
    base_light: [f32; 4],
}

// Four vec4s on top of the 192 bytes of before: the block still fits the 256-byte alignment
// of uniform offsets (llvmpipe's and most GPUs'), so the per-view stride does not grow.
const _: () = assert!(std::mem::size_of::<ViewUniform>() == 256);

/// RGB multipliers in [0, 2] packed as RGBA8 (as WGSL's `unpack4x8unorm(x) * 2` reads it).
fn pack_tint(t: [f32; 3]) -> u32 {
    let q = |v: f32| ((v / 2.0).clamp(0.0, 1.0) * 255.0).round() as u32;
    q(t[0]) | (q(t[1]) << 8) | (q(t[2]) << 16) | (255 << 24)
}

fn mul3(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [(a[0] * b[0]).clamp(0.0, 1.0), (a[1] * b[1]).clamp(0.0, 1.0), (a[2] * b[2]).clamp(0.0, 1.0)]
}

fn v4(v: [f32; 3], w: f32) -> [f32; 4] {
    [v[0], v[1], v[2], w]
}

/// Writes a randomised view's tints, light, sky and ground colours into its uniform block.
fn randomise(u: &mut ViewUniform, look: &Appearance, l: &ViewLook) {
    let mut words = [0u32; 8];
    for (w, t) in words.iter_mut().zip(&l.tint) {
        *w = pack_tint(*t);
    }
    u.tint = [[words[0], words[1], words[2], words[3]], [words[4], words[5], words[6], words[7]]];
    let [x, y, z] = look.light;
    let az = y.atan2(x) + l.light_azimuth;
    let el = (z.clamp(-1.0, 1.0).asin() + l.light_elevation).clamp(0.3, 1.5);
    u.light = [el.cos() * az.cos(), el.cos() * az.sin(), el.sin(), (look.ambient + l.ambient).clamp(0.2, 0.9)];
    u.sky_top = v4(mul3(look.sky_top, l.sky_top), 1.0);
    u.sky_horizon = v4(mul3(look.sky_horizon, l.sky_horizon), 1.0);
    u.ground = v4(mul3(look.ground, l.ground), 1.0);
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum BackendChoice {
    Vulkan,
    Gl,
    Auto,
}

impl BackendChoice {
    fn parse(name: &str) -> Result<Self, RenderError> {
        match name.trim().to_ascii_lowercase().as_str() {
            "vulkan" | "vk" => Ok(BackendChoice::Vulkan),
            "gl" | "gles" | "opengl" | "egl" => Ok(BackendChoice::Gl),
            "auto" | "" => Ok(BackendChoice::Auto),
            _ => Err(RenderError::UnknownBackend(name.to_string())),
        }
    }
    fn backends(self) -> wgpu::Backends {
        match self {
            BackendChoice::Vulkan => wgpu::Backends::VULKAN,
            BackendChoice::Gl => wgpu::Backends::GL,
            BackendChoice::Auto => wgpu::Backends::VULKAN | wgpu::Backends::GL,
        }
    }
    fn name(self) -> &'static str {
        match self {
            BackendChoice::Vulkan => "vulkan",
            BackendChoice::Gl => "gl",
            BackendChoice::Auto => "auto (vulkan or gl)",
        }
    }
}

/// The backend asked for: the config's, else the environment's, else auto.
fn backend_choice(cfg: &RenderConfig) -> Result<BackendChoice, RenderError> {
    match &cfg.backend {
        Some(name) => BackendChoice::parse(name),
        None => match std::env::var(BACKEND_ENV) {
            Ok(name) => BackendChoice::parse(&name),
            Err(_) => Ok(BackendChoice::Auto),
        },
    }
}

/// The best adapter of `backends`, if any. `before_gl` runs first when `backends` has GL.
fn best_adapter(backends: wgpu::Backends, before_gl: Option<fn()>) -> Option<wgpu::Adapter> {
    if backends.contains(wgpu::Backends::GL)
        && let Some(hook) = before_gl
    {
        hook();
    }
    let instance = wgpu::Instance::new(wgpu::InstanceDescriptor {
        backends,
        flags: wgpu::InstanceFlags::empty().with_env(),
        ..wgpu::InstanceDescriptor::new_without_display_handle()
    });
    let mut adapters = pollster::block_on(instance.enumerate_adapters(backends));
    adapters.sort_by_key(|a| adapter_rank(&a.get_info()));
    adapters.into_iter().next()
}

/// Lower is better: real GPUs first, software last; Vulkan before GL, on GPUs and in software.
/// (In software, llvmpipe's GL path draws these batches 15-30 % faster than lavapipe, but its
/// threads slow down everything else in the process: PyTorch inference on 16 images took
/// 31.8 ms beside GL llvmpipe against 4.0 ms beside lavapipe on 2 cores. Training processes
/// run both, so Vulkan wins; `DIRL_RENDER_BACKEND=gl` still picks GL.)
fn adapter_rank(info: &wgpu::AdapterInfo) -> (u8, u8) {
    let kind = match info.device_type {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Other => 3,
        wgpu::DeviceType::Cpu => 4,
    };
    let vulkan = info.backend == wgpu::Backend::Vulkan;
    let api = if vulkan { 0 } else { 1 };
    (kind, api)
}

fn describe(info: &wgpu::AdapterInfo) -> String {
    let backend = match info.backend {
        wgpu::Backend::Vulkan => "Vulkan",
        wgpu::Backend::Gl => "GL",
        other => return format!("{other:?} {}", info.name),
    };
    if info.driver_info.is_empty() {
        format!("{backend} {}", info.name)
    } else {
        format!("{backend} {} ({})", info.name, info.driver_info)
    }
}

/// What a view of one track needs of its mesh: its chunks (index ranges into the shared
/// buffers) and the origin its vertices are relative to.
struct TrackScene {
    chunks: Vec<Chunk>,
    origin: [f64; 3],
    /// The renderer's look under this track's `Graphic` section (its sky and light).
    look: Appearance,
}

/// Draws many first-person views of one track, or of several, in one GPU submission.
///
/// Built once per track (the mesh is uploaded then); [`BatchRenderer::render`] is then called
/// every step with the cameras of all cars. The same cameras give the same bytes on the same
/// backend.
pub struct BatchRenderer {
    device: wgpu::Device,
    queue: wgpu::Queue,
    info: String,
    width: u32,
    height: u32,
    max_views: usize,
    /// Atlas layout: `cols` tiles a row.
    cols: usize,
    padded_bytes_per_row: u32,
    color_view: wgpu::TextureView,
    depth_view: wgpu::TextureView,
    color_texture: wgpu::Texture,
    staging: wgpu::Buffer,
    uniforms: wgpu::Buffer,
    uniform_stride: usize,
    bind_group: wgpu::BindGroup,
    mesh_pipeline: wgpu::RenderPipeline,
    /// The mesh under per-view visual randomisation ([`BatchRenderer::render_looks`]).
    mesh_vr_pipeline: wgpu::RenderPipeline,
    background_pipeline: wgpu::RenderPipeline,
    vertex_buffer: wgpu::Buffer,
    index_buffer: wgpu::Buffer,
    /// One per track the renderer was made for; a view draws the chunks of its own track.
    scenes: Vec<TrackScene>,
    tan_x: f32,
    tan_y: f32,
    scene_triangles: usize,
    clear: wgpu::Color,
    /// Reused every call: the uniform bytes, the draw ranges of all views and where each
    /// view's ranges end.
    uniform_bytes: Vec<u8>,
    ranges: Vec<(u32, u32)>,
    detail_scratch: Vec<(u32, u32)>,
    range_ends: Vec<usize>,
    last_triangles: usize,
    /// Whether views are culled (see [`BatchRenderer::set_culling`]).
    culling: bool,
    errors: Arc<Mutex<Vec<String>>>,
}

impl BatchRenderer {
    /// Builds the track mesh, picks an adapter, and allocates everything a batch of up to
    /// `max_views` views needs.
    pub fn new(track: &Track, max_views: usize, cfg: RenderConfig) -> Result<Self, RenderError> {
        Self::with_tracks(&[track], max_views, cfg)
    }

    /// A renderer for views of several tracks in one batch ([`BatchRenderer::render_on`]
    /// says which track each view is on): one vertex and one index buffer hold every track's
    /// mesh, each relative to its own origin.
    pub fn with_tracks(tracks: &[&Track], max_views: usize, cfg: RenderConfig) -> Result<Self, RenderError> {
        let (width, height) = (cfg.width, cfg.height);
        if width == 0 || height == 0 || width > MAX_SIDE || height > MAX_SIDE {
            return Err(RenderError::BadSize { width, height, reason: format!("each side must be in 1..={MAX_SIDE}") });
        }
        if !(cfg.hfov_deg.is_finite() && cfg.hfov_deg > 0.0 && cfg.hfov_deg < 170.0) {
            return Err(RenderError::BadFov(cfg.hfov_deg));
        }
        if max_views == 0 || max_views > MAX_VIEWS {
            return Err(RenderError::BadMaxViews { max_views, reason: format!("must be in 1..={MAX_VIEWS}") });
        }
        let choice = backend_choice(&cfg)?;

        let look = match cfg.appearance_seed {
            None => Appearance::torcs(),
            Some(seed) => Appearance::randomized(seed),
        };
        if tracks.is_empty() {
            return Err(RenderError::EmptyTrack);
        }
        let mut mesh = SceneMesh { origin: [0.0; 3], vertices: Vec::new(), indices: Vec::new(), chunks: Vec::new() };
        let mut scenes = Vec::with_capacity(tracks.len());
        for track in tracks {
            // Each track in its file's light and sky (its `Graphic` section).
            let track_look = look.under(&track.look.graphic);
            let m: SceneMesh = scene::build(track, &track_look);
            if m.indices.is_empty() {
                return Err(RenderError::EmptyTrack);
            }
            let (vbase, ibase) = (mesh.vertices.len() as u32, mesh.indices.len() as u32);
            mesh.vertices.extend_from_slice(&m.vertices);
            mesh.indices.extend(m.indices.iter().map(|&i| i + vbase));
            let chunks = m
                .chunks
                .into_iter()
                .map(|c| Chunk { first: c.first + ibase, detail_first: c.detail_first + ibase, ..c })
                .collect();
            scenes.push(TrackScene { chunks, origin: m.origin, look: track_look });
        }

        // Auto: Vulkan's best adapter (a GPU before lavapipe); GL only where Vulkan has none.
        // GL is not even probed otherwise: creating an EGL display loads Mesa's GL driver, and
        // with it the system's LLVM into the global symbol scope (docs/rendering.md).
        let adapter = match choice {
            BackendChoice::Auto => best_adapter(wgpu::Backends::VULKAN, None)
                .or_else(|| best_adapter(wgpu::Backends::GL, cfg.before_gl)),
            c => best_adapter(c.backends(), cfg.before_gl),
        };
        let Some(adapter) = adapter else {
            return Err(RenderError::NoAdapter {
                backend: choice.name().to_string(),
                packages: SOFTWARE_RENDER_PACKAGES,
                env: BACKEND_ENV,
            });
        };
        let info = describe(&adapter.get_info());
        let device_err = |message: String| RenderError::Device { adapter: info.clone(), message };

        let limits = adapter.limits();
        let max_dim = limits.max_texture_dimension_2d;
        if width > max_dim || height > max_dim {
            return Err(RenderError::BadSize {
                width,
                height,
                reason: format!("the adapter's largest texture side is {max_dim}"),
            });
        }
        let cols = ((max_views as f64).sqrt().ceil() as usize).min((max_dim / width) as usize).max(1);
        let rows = max_views.div_ceil(cols);
        if rows as u64 * height as u64 > max_dim as u64 {
            return Err(RenderError::BadMaxViews {
                max_views,
                reason: format!(
                    "{max_views} views of {width}x{height} do not fit the adapter's largest texture ({max_dim}x{max_dim}); use fewer views a renderer"
                ),
            });
        }
        let atlas_w = cols as u32 * width;
        let atlas_h = rows as u32 * height;

        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("dirl-render"),
            required_features: wgpu::Features::empty(),
            required_limits: limits.clone(),
            memory_hints: wgpu::MemoryHints::Performance,
            ..Default::default()
        }))
        .map_err(|e| device_err(format!("cannot open the device: {e}")))?;

        let errors: Arc<Mutex<Vec<String>>> = Arc::new(Mutex::new(Vec::new()));
        {
            let errors = errors.clone();
            device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
                if let Ok(mut v) = errors.lock() {
                    v.push(e.to_string());
                }
            }));
        }
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);

        let uniform_align = limits.min_uniform_buffer_offset_alignment.max(1) as usize;
        let uniform_size = std::mem::size_of::<ViewUniform>();
        let uniform_stride = uniform_size.div_ceil(uniform_align) * uniform_align;
        let uniforms = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("dirl-render views"),
            size: (uniform_stride * max_views) as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let bind_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("dirl-render view layout"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX | wgpu::ShaderStages::FRAGMENT,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: true,
                    min_binding_size: NonZeroU64::new(uniform_size as u64),
                },
                count: None,
            }],
        });
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("dirl-render views"),
            layout: &bind_layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                    buffer: &uniforms,
                    offset: 0,
                    size: NonZeroU64::new(uniform_size as u64),
                }),
            }],
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("dirl-render"),
            bind_group_layouts: &[Some(&bind_layout)],
            immediate_size: 0,
        });
        let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("dirl-render shader"),
            source: wgpu::ShaderSource::Wgsl(Cow::Borrowed(include_str!("shader.wgsl"))),
        });
        let target = [Some(wgpu::ColorTargetState {
            format: COLOR_FORMAT,
            blend: None,
            write_mask: wgpu::ColorWrites::ALL,
        })];
        // The plain pipeline reads position and colour only; the randomised one the normal and
        // surface class too.
        let vertex_layout = [Some(wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<Vertex>() as u64,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &wgpu::vertex_attr_array![0 => Float32x3, 1 => Unorm8x4],
        })];
        let vr_vertex_layout = [Some(wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<Vertex>() as u64,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &wgpu::vertex_attr_array![0 => Float32x3, 1 => Unorm8x4, 2 => Snorm8x4],
        })];
        let pipeline = |label: &str, vs: &str, fs: &str, buffers: &[Option<wgpu::VertexBufferLayout>], depth: bool| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(label),
                layout: Some(&layout),
                vertex: wgpu::VertexState {
                    module: &shader,
                    entry_point: Some(vs),
                    compilation_options: Default::default(),
                    buffers,
                },
                primitive: wgpu::PrimitiveState {
                    topology: wgpu::PrimitiveTopology::TriangleList,
                    cull_mode: None,
                    ..Default::default()
                },
                depth_stencil: Some(wgpu::DepthStencilState {
                    format: DEPTH_FORMAT,
                    depth_write_enabled: Some(depth),
                    depth_compare: Some(wgpu::CompareFunction::Less),
                    stencil: Default::default(),
                    bias: Default::default(),
                }),
                multisample: Default::default(),
                fragment: Some(wgpu::FragmentState {
                    module: &shader,
                    entry_point: Some(fs),
                    compilation_options: Default::default(),
                    targets: &target,
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        let mesh_pipeline = pipeline("dirl-render mesh", "vs_mesh", "fs_mesh", &vertex_layout, true);
        let mesh_vr_pipeline = pipeline("dirl-render mesh, randomised", "vs_mesh_vr", "fs_mesh", &vr_vertex_layout, true);
        let background_pipeline = pipeline("dirl-render background", "vs_background", "fs_background", &[], false);

        let vertex_buffer = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("dirl-render track mesh"),
            contents: bytemuck::cast_slice(&mesh.vertices),
            usage: wgpu::BufferUsages::VERTEX,
        });
        let index_buffer = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("dirl-render track mesh indices"),
            contents: bytemuck::cast_slice(&mesh.indices),
            usage: wgpu::BufferUsages::INDEX,
        });

        let extent = wgpu::Extent3d { width: atlas_w, height: atlas_h, depth_or_array_layers: 1 };
        let texture = |label: &str, format: wgpu::TextureFormat, usage: wgpu::TextureUsages| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size: extent,
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats: &[],
            })
        };
        let color_texture = texture(
            "dirl-render atlas",
            COLOR_FORMAT,
            wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
        );
        let depth_texture = texture("dirl-render depth", DEPTH_FORMAT, wgpu::TextureUsages::RENDER_ATTACHMENT);
        let color_view = color_texture.create_view(&Default::default());
        let depth_view = depth_texture.create_view(&Default::default());

        let align = wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let padded_bytes_per_row = (atlas_w * 4).div_ceil(align) * align;
        let staging = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("dirl-render readback"),
            size: padded_bytes_per_row as u64 * atlas_h as u64,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });

        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(device_err(format!("setting up the pipelines failed: {e}")));
        }
        if let Some(e) = errors.lock().ok().and_then(|mut v| v.pop()) {
            return Err(device_err(e));
        }

        let (tan_x, tan_y) = view::half_tangents(cfg.hfov_deg, width, height);
        let h = look.sky_horizon;
        let clear = wgpu::Color { r: h[0] as f64, g: h[1] as f64, b: h[2] as f64, a: 1.0 };
        Ok(BatchRenderer {
            device,
            queue,
            info,
            width,
            height,
            max_views,
            cols,
            padded_bytes_per_row,
            color_view,
            depth_view,
            color_texture,
            staging,
            uniforms,
            uniform_stride,
            bind_group,
            mesh_pipeline,
            mesh_vr_pipeline,
            background_pipeline,
            vertex_buffer,
            index_buffer,
            scene_triangles: mesh.triangles(),
            scenes,
            tan_x,
            tan_y,
            clear,
            uniform_bytes: vec![0u8; uniform_stride * max_views],
            ranges: Vec::new(),
            detail_scratch: Vec::new(),
            range_ends: Vec::with_capacity(max_views),
            last_triangles: 0,
            culling: true,
            errors,
        })
    }

    /// The backend and device, e.g. `Vulkan llvmpipe (LLVM 15.0.6, 256 bits) (Mesa 22.3.6 ...)`.
    pub fn adapter_info(&self) -> String {
        self.info.clone()
    }

    pub fn width(&self) -> u32 {
        self.width
    }

    pub fn height(&self) -> u32 {
        self.height
    }

    pub fn max_views(&self) -> usize {
        self.max_views
    }

    /// Triangles in the whole track mesh.
    pub fn scene_triangles(&self) -> usize {
        self.scene_triangles
    }

    /// Triangles submitted by the last [`render`](Self::render), all views together
    /// (including one background triangle a view).
    pub fn last_triangles(&self) -> usize {
        self.last_triangles
    }

    /// Turns the per-view frustum culling on (the default) or off. Off, every view draws
    /// every chunk within the draw distances (main parts within [`view::REACH`] of the eye,
    /// detail parts within [`view::DETAIL_REACH`]) whatever it looks at: the same images,
    /// only slower, unless culling removed something visible. For tests
    /// (`tests/image_content.rs` compares the two) and debugging.
    pub fn set_culling(&mut self, on: bool) {
        self.culling = on;
    }

    /// Whether views are culled (see [`set_culling`](Self::set_culling)).
    pub fn culling(&self) -> bool {
        self.culling
    }

    /// Bytes of one image (`3 * height * width`).
    pub fn image_bytes(&self) -> usize {
        3 * self.width as usize * self.height as usize
    }

    /// Draws `cameras.len()` views (at most `max_views`) in one submission, reads them back
    /// once and writes them as RGB channel-first `u8` into `out`: view `i` is
    /// `out[i * 3 * H * W..(i + 1) * 3 * H * W]`, channel `c`, row `y`, column `x` at
    /// `c * H * W + y * W + x` within it. `out.len()` must be `cameras.len() * 3 * H * W`.
    pub fn render(&mut self, cameras: &[Camera], out: &mut [u8]) -> Result<(), RenderError> {
        self.draw(cameras, None, None, out)
    }

    /// [`BatchRenderer::render`] for a renderer made [`with_tracks`](Self::with_tracks): view
    /// `i` is on track `track_of[i]` (an index into the tracks it was made with).
    pub fn render_on(&mut self, cameras: &[Camera], track_of: &[usize], out: &mut [u8]) -> Result<(), RenderError> {
        self.render_looks(cameras, track_of, None, out)
    }

    /// [`BatchRenderer::render_on`] with a [`ViewLook`] a view (`looks[i]` for view `i`):
    /// each view's colours, sky and light changed in the shaders, in the same single pass.
    /// `None` draws the renderer's look unchanged, byte for byte. The cameras are used as given: apply [`ViewLook::jitter`] first for the
    /// camera jitter.
    pub fn render_looks(
        &mut self,
        cameras: &[Camera],
        track_of: &[usize],
        looks: Option<&[ViewLook]>,
        out: &mut [u8],
    ) -> Result<(), RenderError> {
        if let Some(l) = looks
            && l.len() != cameras.len()
        {
            return Err(RenderError::BadTracks(format!("{} looks for {} views", l.len(), cameras.len())));
        }
        if track_of.len() != cameras.len() {
            return Err(RenderError::BadTracks(format!("{} track indices for {} views", track_of.len(), cameras.len())));
        }
        if let Some((i, &k)) = track_of.iter().enumerate().find(|(_, k)| **k >= self.scenes.len()) {
            return Err(RenderError::BadTracks(format!("view {i} is on track {k}, but the renderer has {}", self.scenes.len())));
        }
        self.draw(cameras, Some(track_of), looks, out)
    }

    fn draw(
        &mut self,
        cameras: &[Camera],
        track_of: Option<&[usize]>,
        looks: Option<&[ViewLook]>,
        out: &mut [u8],
    ) -> Result<(), RenderError> {
        let n = cameras.len();
        if n > self.max_views {
            return Err(RenderError::TooManyViews { requested: n, max: self.max_views });
        }
        let expected = n * self.image_bytes();
        if out.len() != expected {
            return Err(RenderError::BadOutput {
                got: out.len(),
                expected,
                views: n,
                width: self.width,
                height: self.height,
            });
        }
        if n == 0 {
            self.last_triangles = 0;
            return Ok(());
        }

        // Per view: uniforms and the chunks to draw.
        self.ranges.clear();
        self.range_ends.clear();
        for (i, cam) in cameras.iter().enumerate() {
            let scene = &self.scenes[track_of.map_or(0, |t| t[i])];
            let f = view::frame(cam, scene.origin).map_err(|reason| RenderError::BadCamera { index: i, reason })?;
            let look = &scene.look;
            let base_light = v4(look.light, look.ambient);
            let mut u = ViewUniform {
                view_proj: view::view_proj(&f, self.tan_x, self.tan_y).to_cols_array_2d(),
                eye: v4(f.eye.to_array(), 1.0),
                fwd: v4(f.fwd.to_array(), 0.0),
                right: v4((-f.left * self.tan_x).to_array(), 0.0),
                up: v4((f.up * self.tan_y).to_array(), 0.0),
                sky_top: v4(look.sky_top, 1.0),
                sky_horizon: v4(look.sky_horizon, 1.0),
                ground: v4(look.ground, 1.0),
                fog: [FOG_START, FOG_END, FOG_MAX, GROUND_EYE_HEIGHT],
                tint: [[0; 4]; 2],
                light: base_light,
                base_light,
            };
            if let Some(l) = looks {
                randomise(&mut u, look, &l[i]);
            }
            let at = i * self.uniform_stride;
            self.uniform_bytes[at..at + std::mem::size_of::<ViewUniform>()].copy_from_slice(bytemuck::bytes_of(&u));
            view::cull(&f, self.tan_x, self.tan_y, &scene.chunks, self.culling, &mut self.ranges, &mut self.detail_scratch);
            self.range_ends.push(self.ranges.len());
        }
        self.last_triangles = n + self.ranges.iter().map(|r| r.1 as usize).sum::<usize>() / 3;

        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        self.queue.write_buffer(&self.uniforms, 0, &self.uniform_bytes[..n * self.uniform_stride]);
        let mut encoder =
            self.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("dirl-render batch") });
        {
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("dirl-render views"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: &self.color_view,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations { load: wgpu::LoadOp::Clear(self.clear), store: wgpu::StoreOp::Store },
                })],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &self.depth_view,
                    depth_ops: Some(wgpu::Operations { load: wgpu::LoadOp::Clear(1.0), store: wgpu::StoreOp::Discard }),
                    stencil_ops: None,
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            let (w, h) = (self.width, self.height);
            let tile = |i: usize| ((i % self.cols) as u32 * w, (i / self.cols) as u32 * h);
            // The track mesh of every view first, then the sky and ground behind it: the
            // background is depth-tested at the far plane, so only uncovered pixels shade it.
            pass.set_pipeline(if looks.is_some() { &self.mesh_vr_pipeline } else { &self.mesh_pipeline });
            pass.set_vertex_buffer(0, self.vertex_buffer.slice(..));
            pass.set_index_buffer(self.index_buffer.slice(..), wgpu::IndexFormat::Uint32);
            let mut start = 0;
            for i in 0..n {
                let end = self.range_ends[i];
                if end > start {
                    let (x, y) = tile(i);
                    pass.set_viewport(x as f32, y as f32, w as f32, h as f32, 0.0, 1.0);
                    pass.set_scissor_rect(x, y, w, h);
                    pass.set_bind_group(0, &self.bind_group, &[(i * self.uniform_stride) as u32]);
                    for &(first, count) in &self.ranges[start..end] {
                        pass.draw_indexed(first..first + count, 0, 0..1);
                    }
                }
                start = end;
            }
            pass.set_pipeline(&self.background_pipeline);
            for i in 0..n {
                let (x, y) = tile(i);
                pass.set_viewport(x as f32, y as f32, w as f32, h as f32, 0.0, 1.0);
                pass.set_scissor_rect(x, y, w, h);
                pass.set_bind_group(0, &self.bind_group, &[(i * self.uniform_stride) as u32]);
                pass.draw(0..3, 0..1);
            }
        }
        let used_cols = n.min(self.cols);
        let used_rows = n.div_ceil(self.cols);
        let copy_h = used_rows as u32 * self.height;
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: &self.color_texture,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &self.staging,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(self.padded_bytes_per_row),
                    rows_per_image: Some(copy_h),
                },
            },
            wgpu::Extent3d { width: used_cols as u32 * self.width, height: copy_h, depth_or_array_layers: 1 },
        );
        let index = self.queue.submit(Some(encoder.finish()));
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(RenderError::Device { adapter: self.info.clone(), message: e.to_string() });
        }

        let readback_err = |message: String| RenderError::Readback { adapter: self.info.clone(), message };
        let bytes = self.padded_bytes_per_row as u64 * copy_h as u64;
        let slice = self.staging.slice(..bytes);
        let (tx, rx) = std::sync::mpsc::sync_channel(1);
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        wait_for(&self.device, index).map_err(|e| readback_err(format!("waiting for the device: {e}")))?;
        match rx.try_recv() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => return Err(readback_err(format!("mapping the readback buffer: {e}"))),
            Err(_) => return Err(readback_err("the readback buffer was not mapped after the wait".into())),
        }
        {
            let data = slice.get_mapped_range().map_err(|e| readback_err(format!("{e}")))?;
            convert(&data, out, n, self.cols, self.width as usize, self.height as usize, self.padded_bytes_per_row as usize);
        }
        self.staging.unmap();
        if let Some(e) = self.errors.lock().ok().and_then(|mut v| v.pop()) {
            return Err(RenderError::Device { adapter: self.info.clone(), message: e });
        }
        Ok(())
    }
}

/// Waits for the submission `index`, in up to `WAIT_SLICES` waits of `WAIT_SLICE`.
fn wait_for(device: &wgpu::Device, index: wgpu::SubmissionIndex) -> Result<(), wgpu::PollError> {
    let mut waits = 1;
    loop {
        match device.poll(wgpu::PollType::Wait { submission_index: Some(index.clone()), timeout: Some(WAIT_SLICE) }) {
            Err(wgpu::PollError::Timeout) if waits < WAIT_SLICES => waits += 1,
            result => return result.map(|_| ()),
        }
    }
}

/// RGBA atlas rows -> RGB channel-first images.
fn convert(data: &[u8], out: &mut [u8], n: usize, cols: usize, w: usize, h: usize, bpr: usize) {
    let plane = w * h;
    for (i, image) in out.chunks_exact_mut(3 * plane).take(n).enumerate() {
        let (tx, ty) = (i % cols, i / cols);
        let (r, rest) = image.split_at_mut(plane);
        let (g, b) = rest.split_at_mut(plane);
        for y in 0..h {
            let src = &data[(ty * h + y) * bpr + tx * w * 4..][..w * 4];
            let dst = y * w..(y + 1) * w;
            for (((px, r), g), b) in src.chunks_exact(4).zip(&mut r[dst.clone()]).zip(&mut g[dst.clone()]).zip(&mut b[dst]) {
                *r = px[0];
                *g = px[1];
                *b = px[2];
            }
        }
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn renderer_can_move_between_threads() {
        fn send<T: Send>() {}
        send::<super::BatchRenderer>();
    }
}
