//! stc-experiments' tests: the paper's claims, the plots, reproducibility, and each module's
//! own (capacity, channel, montecarlo, poses, search, sweep, tables).

mod capacity;
mod channel;
mod claims;
mod montecarlo;
mod plots;
mod poses;
mod reproducibility;
mod search;
mod sweep;
mod tables;
