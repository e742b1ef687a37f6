//! Arbitrary bytes as a recording: mwr's gate (`src/dash/mcap_check.rs`,
//! included as it is) and then the `mcap` crate's readers over what the
//! gate lets through, as `mwr replay` and the start-up recovery read them.
//! Nothing may panic, and nothing may allocate beyond what libFuzzer's
//! `-rss_limit_mb` / `-malloc_limit_mb` allow: either would be a crash.
//! (libFuzzer's panic hook aborts before the gate's `catch_unwind` can
//! catch anything, so a crate bug the gate does not foresee shows here.)
#![no_main]

#[path = "../../src/dash/mcap_check.rs"]
#[allow(dead_code)]
mod mcap_check;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = mcap_check::read_guarded(data, |bytes, _| {
        let opts = || mcap::read::Options::IgnoreEndMagic.into();
        if let Ok(records) = mcap::read::LinearReader::new_with_options(bytes, opts()) {
            for r in records {
                if r.is_err() {
                    break;
                }
            }
        }
        if let Ok(messages) = mcap::MessageStream::new_with_options(bytes, opts()) {
            for m in messages {
                if m.is_err() {
                    break;
                }
            }
        }
    });
});
