//! `siloflow check NAME`: self-checks against exact results, printing a table and ending with
//! one line `PASS name ...` or `FAIL name ...`.

pub mod ckm;
pub mod ckm_shapes;
pub mod lattices;
pub mod stress;
pub mod vm_limit;
pub mod walks;

/// The outcome of a check: the report and whether every criterion held.
#[derive(Debug, Clone)]
pub struct CheckReport {
    /// Lines to print, the verdict last.
    pub text: String,
    /// Whether the check passed.
    pub passed: bool,
}
