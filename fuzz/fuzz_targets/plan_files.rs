//! Trajectory and rig files (JSON or TOML, by the first byte), validated and sampled as render
//! does, and conditions files.
#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let Some((&kind, rest)) = data.split_first() else { return };
    let Ok(text) = std::str::from_utf8(rest) else { return };
    let toml_syntax = kind & 1 == 1;
    match kind % 6 / 2 {
        0 => {
            let t: Result<ref_rig::Trajectory, String> = if toml_syntax {
                toml::from_str(text).map_err(|e| e.to_string())
            } else {
                serde_json::from_str(text).map_err(|e| e.to_string())
            };
            if let Ok(t) = t
                && t.validate().is_ok()
            {
                let poses = t.sample(&|_, _| 0.0);
                assert!(poses.len() as u64 <= ref_rig::MAX_POSES);
            }
        }
        1 => {
            let r: Result<ref_rig::Rig, String> = if toml_syntax {
                toml::from_str(text).map_err(|e| e.to_string())
            } else {
                serde_json::from_str(text).map_err(|e| e.to_string())
            };
            if let Ok(r) = r {
                let _ = r.validate();
            }
        }
        _ => {
            let _ = ref_conditions::ConditionsFile::parse(text, toml_syntax, std::path::Path::new("fuzz.toml"));
        }
    }
});
