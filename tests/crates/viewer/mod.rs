//! stc-viewer's tests: its contract with its caller, and its modules' own (the feed's path
//! decimation, colours and timestamps; the messages' JSON Schemas).

mod contract;
mod feed;
mod messages;
