//! stc-experiments' integration tests: the paper's claims, the plots, reproducibility.

mod claims;
mod plots;
mod reproducibility;
