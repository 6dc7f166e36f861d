//! CPU implementations on [`crate::PlanarRgb`] / [`crate::Plane`], for dataset making: the same
//! names and equations as the tensor functions at the crate root, O(1) per pixel where a window is
//! involved, single-threaded (parallelise over frames).

pub(crate) mod airlight;
mod dark;
pub(crate) mod filters;
pub(crate) mod guided;
mod model;
mod transmission;

pub use airlight::estimate_airlight;
pub use dark::dark_channel;
pub use filters::{box_mean, max_filter, min_filter};
pub use guided::{guided_filter_color, guided_filter_gray};
pub use model::{clear_from_hazy, hazy_from_clear, ray_distance, transmission_from_distance};
pub use transmission::traditional_transmission;
