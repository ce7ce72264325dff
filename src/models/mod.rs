//! The three models of drainage, each behind the [`crate::model::Model`] trait.

pub mod ckm;
pub mod spot;
pub mod void;
