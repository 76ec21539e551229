//! The NPY reader on arbitrary bytes: an array whose shape matches its values, or an error
//! naming the file; never a panic or an allocation the file's length cannot back.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;
use mvc_train::io::parse_npy;

fuzz_target!(|data: &[u8]| {
    if let Ok(a) = parse_npy(data, Path::new("fuzz.npy")) {
        assert_eq!(a.shape.iter().product::<usize>(), a.data.len());
    }
});
