//! # dirl-render
//!
//! A headless wgpu batch renderer of first-person (driver's-eye) camera images of cars on a
//! dirl track: the DIRL paper's 64x64 RGB observations.
//!
//! - [`scene`]: the track as a flat-shaded triangle mesh (road, edge lines, kerbs, run-off,
//!   barriers, trackside objects), cut into chunks along the track.
//! - [`view`]: cameras, projection and the per-view culling of chunks.
//! - [`BatchRenderer`]: draws N views in one submission into an atlas texture, reads it back
//!   once and writes the images channel-first (`N x 3 x H x W`, `u8`).
//!
//! ```no_run
//! use dirl_render::{BatchRenderer, Camera, RenderConfig};
//! let track = dirl_sim::Track::load("dirl-speedway").unwrap();
//! let mut renderer = BatchRenderer::new(&track, 256, RenderConfig::default()).unwrap();
//! let cameras: Vec<Camera> = (0..256).map(|i| Camera::on_track(&track, 5.0 * i as f64, 0.0, 1.1)).collect();
//! let mut images = vec![0u8; 256 * 3 * 64 * 64];
//! renderer.render(&cameras, &mut images).unwrap();
//! ```
//!
//! See `docs/rendering.md` for the scene, the backends and how the batching works.

pub mod batch;
mod renderer;
pub mod scene;
pub mod view;

pub use batch::ViewLook;
pub use renderer::{BatchRenderer, MAX_VIEWS};
pub use view::Camera;

use thiserror::Error;

/// Environment variable that picks the backend when [`RenderConfig::backend`] is `None`:
/// `vulkan`, `gl` or `auto`.
pub const BACKEND_ENV: &str = "DIRL_RENDER_BACKEND";

/// Debian packages that provide software rendering (Mesa's lavapipe and llvmpipe).
pub const SOFTWARE_RENDER_PACKAGES: &str = "mesa-vulkan-drivers libvulkan1 (Vulkan: lavapipe), libegl1 libgl1-mesa-dri libgles2 (GL: llvmpipe)";

/// How to render.
#[derive(Clone, Debug)]
pub struct RenderConfig {
    /// Image width in pixels (default 64).
    pub width: u32,
    /// Image height in pixels (default 64).
    pub height: u32,
    /// Horizontal field of view in degrees (default 65).
    pub hfov_deg: f32,
    /// `"vulkan"`, `"gl"` or `"auto"`; `None` reads [`BACKEND_ENV`], and without it is `auto`
    /// (Vulkan's best adapter, a GPU before lavapipe; GL only where Vulkan has no adapter).
    pub backend: Option<String>,
    /// `None`: the fixed TORCS-like look. `Some(seed)`: colours of road, grass, sky, walls and
    /// objects, and the light's direction, drawn from the seed.
    pub appearance_seed: Option<u64>,
    /// Called once, just before a GL (EGL) instance is created, never for Vulkan. Mesa's GL
    /// drivers load the system's LLVM into the process's global symbol scope, where it takes
    /// the place of the LLVM of any library loaded after it that exports LLVM's symbols
    /// (PyTorch's triton): the Python binding uses this to load such libraries first
    /// (docs/rendering.md, "Beside PyTorch").
    pub before_gl: Option<fn()>,
}

impl Default for RenderConfig {
    fn default() -> Self {
        RenderConfig { width: 64, height: 64, hfov_deg: 65.0, backend: None, appearance_seed: None, before_gl: None }
    }
}

/// Everything that can go wrong; the messages name the problem.
#[derive(Debug, Error)]
pub enum RenderError {
    #[error(
        "no graphics adapter found for backend {backend}: install a GPU driver or Mesa's software renderers (Debian: {packages}); set {env}=vulkan or gl to choose one"
    )]
    NoAdapter { backend: String, packages: &'static str, env: &'static str },
    #[error("unknown render backend {0:?}: expected \"vulkan\", \"gl\" or \"auto\" (from RenderConfig.backend or {env})", env = BACKEND_ENV)]
    UnknownBackend(String),
    #[error("bad image size {width}x{height}: {reason}")]
    BadSize { width: u32, height: u32, reason: String },
    #[error("bad field of view {0} degrees: it must be in (0, 170)")]
    BadFov(f32),
    #[error("bad max_views {max_views}: {reason}")]
    BadMaxViews { max_views: usize, reason: String },
    #[error("too many views: {requested} cameras, but this renderer was made for at most {max}")]
    TooManyViews { requested: usize, max: usize },
    #[error("output buffer has {got} bytes, expected {expected} ({views} views x 3 x {height} x {width})")]
    BadOutput { got: usize, expected: usize, views: usize, width: u32, height: u32 },
    #[error("camera {index}: {reason}")]
    BadCamera { index: usize, reason: String },
    #[error("the track has no geometry to draw (or no track was given)")]
    EmptyTrack,
    #[error("bad track indices: {0}")]
    BadTracks(String),
    #[error("graphics device error ({adapter}): {message}")]
    Device { adapter: String, message: String },
    #[error("reading the images back failed ({adapter}): {message}")]
    Readback { adapter: String, message: String },
}
