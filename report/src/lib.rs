//! What a person looks at, with no physics, renderer or model: contact sheets of a scenario's
//! views ([`sheet`]), PNG bar charts and curves in a built-in font ([`plot`]), label statistics
//! accumulated label by label ([`labels`]), a bounded random gallery ([`gallery`]), HTML
//! escaping ([`html`]) and the static dataset report of `farm inspect --report` ([`dataset`]).
//! The coordinator's console and the trainer share these, so a page and a report say the same.

pub mod dataset;
pub mod error;
pub mod gallery;
pub mod html;
pub mod labels;
pub mod plot;
pub mod sheet;

pub use dataset::ReportStats;
pub use error::{ReportError, Result};
pub use gallery::{Gallery, MAX_GALLERY};
pub use labels::LabelStats;
