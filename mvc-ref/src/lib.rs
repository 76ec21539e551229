//! placeholder-free lib, filled below
