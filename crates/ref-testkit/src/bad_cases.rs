//! Damaged scene files, one per failure the importers must report (used by the library
//! tests in `bad_input.rs` and the end-to-end CLI tests in `cli.rs`).

use base64::Engine as _;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};

/// A damaged input and what its error message must mention (besides the file name).
pub struct Case {
    pub name: &'static str,
    /// Writes the files into the folder and returns the path to load.
    pub write: fn(&Path) -> PathBuf,
    /// Every one of these must appear in the error message.
    pub expect: &'static [&'static str],
}

/// A valid one-triangle glTF (3 positions, 3 u16 indices) as JSON + bin.
pub fn triangle() -> (Value, Vec<u8>) {
    let mut bin = Vec::new();
    for v in [[0.0f32, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]] {
        for c in v {
            bin.extend(c.to_le_bytes());
        }
    }
    for i in [0u16, 1, 2] {
        bin.extend(i.to_le_bytes());
    }
    bin.extend([0, 0]);
    let json = json!({
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
        "buffers": [{"byteLength": bin.len(), "uri": "tri.bin"}],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": 36},
            {"buffer": 0, "byteOffset": 36, "byteLength": 6}
        ],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3", "min": [0,0,0], "max": [1,1,0]},
            {"bufferView": 1, "componentType": 5123, "count": 3, "type": "SCALAR"}
        ]
    });
    (json, bin)
}

fn write_gltf(dir: &Path, json: &Value, bin: &[u8]) -> PathBuf {
    let path = dir.join("scene.gltf");
    std::fs::write(dir.join("tri.bin"), bin).unwrap_or_else(|e| panic!("{e}"));
    std::fs::write(&path, serde_json::to_vec_pretty(json).unwrap_or_default()).unwrap_or_else(|e| panic!("{e}"));
    path
}

/// A GLB holding `json` and `bin` (buffer 0 without URI).
pub fn glb_bytes(json: &Value, bin: &[u8]) -> Vec<u8> {
    let mut json = json.clone();
    json["buffers"][0] = json!({"byteLength": bin.len()});
    let mut j = serde_json::to_vec(&json).unwrap_or_default();
    while !j.len().is_multiple_of(4) {
        j.push(b' ');
    }
    let mut b = bin.to_vec();
    while !b.len().is_multiple_of(4) {
        b.push(0);
    }
    let total = 12 + 8 + j.len() + 8 + b.len();
    let mut out = Vec::with_capacity(total);
    out.extend(b"glTF");
    out.extend(2u32.to_le_bytes());
    out.extend((total as u32).to_le_bytes());
    out.extend((j.len() as u32).to_le_bytes());
    out.extend(0x4E4F_534Au32.to_le_bytes());
    out.extend(&j);
    out.extend((b.len() as u32).to_le_bytes());
    out.extend(0x004E_4942u32.to_le_bytes());
    out.extend(&b);
    out
}

fn edited(dir: &Path, edit: fn(&mut Value, &mut Vec<u8>)) -> PathBuf {
    let (mut json, mut bin) = triangle();
    edit(&mut json, &mut bin);
    write_gltf(dir, &json, &bin)
}

fn textured(dir: &Path, image_uri: &str) -> PathBuf {
    let (mut json, mut bin) = triangle();
    let uv_offset = bin.len();
    for v in [[0.0f32, 0.0], [1.0, 0.0], [0.0, 1.0]] {
        for c in v {
            bin.extend(c.to_le_bytes());
        }
    }
    json["buffers"][0]["byteLength"] = json!(bin.len());
    if let Some(v) = json["bufferViews"].as_array_mut() {
        v.push(json!({"buffer": 0, "byteOffset": uv_offset, "byteLength": 24}));
    }
    if let Some(a) = json["accessors"].as_array_mut() {
        a.push(json!({"bufferView": 2, "componentType": 5126, "count": 3, "type": "VEC2"}));
    }
    json["meshes"][0]["primitives"][0]["attributes"]["TEXCOORD_0"] = json!(2);
    json["meshes"][0]["primitives"][0]["material"] = json!(0);
    json["materials"] = json!([{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}]);
    json["textures"] = json!([{"source": 0}]);
    json["images"] = json!([{"uri": image_uri}]);
    write_gltf(dir, &json, &bin)
}

/// A PNG whose header declares `w` x `h` (the body is a single valid-looking IDAT-less stub).
fn forged_png(w: u32, h: u32) -> Vec<u8> {
    let mut out = b"\x89PNG\r\n\x1a\n".to_vec();
    let mut ihdr = b"IHDR".to_vec();
    ihdr.extend(w.to_be_bytes());
    ihdr.extend(h.to_be_bytes());
    ihdr.extend([8, 2, 0, 0, 0]);
    out.extend(13u32.to_be_bytes());
    out.extend(&ihdr);
    out.extend(crc32(&ihdr).to_be_bytes());
    out
}

fn crc32(data: &[u8]) -> u32 {
    let mut crc = 0xFFFF_FFFFu32;
    for &b in data {
        crc ^= u32::from(b);
        for _ in 0..8 {
            crc = if crc & 1 != 0 { (crc >> 1) ^ 0xEDB8_8320 } else { crc >> 1 };
        }
    }
    !crc
}

fn obj(dir: &Path, obj: &str, mtl: Option<&str>) -> PathBuf {
    let path = dir.join("scene.obj");
    std::fs::write(&path, obj).unwrap_or_else(|e| panic!("{e}"));
    if let Some(m) = mtl {
        std::fs::write(dir.join("scene.mtl"), m).unwrap_or_else(|e| panic!("{e}"));
    }
    path
}

/// Every damaged input.
pub fn cases() -> Vec<Case> {
    vec![
        Case {
            name: "truncated glb",
            write: |d| {
                let (json, bin) = triangle();
                let bytes = glb_bytes(&json, &bin);
                let p = d.join("truncated.glb");
                std::fs::write(&p, &bytes[..bytes.len() - 10]).unwrap_or_else(|e| panic!("{e}"));
                p
            },
            expect: &["truncated GLB"],
        },
        Case {
            name: "glb header only",
            write: |d| {
                let p = d.join("header.glb");
                std::fs::write(&p, b"glTF\x02\x00\x00\x00").unwrap_or_else(|e| panic!("{e}"));
                p
            },
            expect: &["truncated GLB"],
        },
        Case {
            name: "invalid json",
            write: |d| {
                let p = d.join("bad.gltf");
                std::fs::write(&p, b"{\"asset\": {\"version\": \"2.0\"}, \"nodes\": [")
                    .unwrap_or_else(|e| panic!("{e}"));
                p
            },
            expect: &["invalid JSON", "line 1"],
        },
        Case {
            name: "not a gltf document",
            write: |d| {
                let p = d.join("notgltf.gltf");
                std::fs::write(&p, b"{\"nodes\": 5}").unwrap_or_else(|e| panic!("{e}"));
                p
            },
            expect: &["not a valid glTF 2.0 document"],
        },
        Case {
            name: "missing bin",
            write: |d| {
                let p = edited(d, |_, _| {});
                std::fs::remove_file(d.join("tri.bin")).unwrap_or_else(|e| panic!("{e}"));
                p
            },
            expect: &["tri.bin", "cannot read"],
        },
        Case {
            name: "missing texture",
            write: |d| textured(d, "missing.png"),
            expect: &["image 0", "missing.png", "cannot read"],
        },
        Case {
            name: "corrupt texture",
            write: |d| {
                std::fs::write(d.join("corrupt.png"), b"\x89PNG\r\n\x1a\nthis is not a png")
                    .unwrap_or_else(|e| panic!("{e}"));
                textured(d, "corrupt.png")
            },
            expect: &["image 0", "decode"],
        },
        Case {
            name: "texture declaring 100000x100000 pixels",
            write: |d| {
                let png = base64::engine::general_purpose::STANDARD.encode(forged_png(100_000, 100_000));
                let uri = format!("data:image/png;base64,{png}");
                let p = textured(d, "placeholder.png");
                let text = std::fs::read_to_string(&p).unwrap_or_default().replace("placeholder.png", &uri);
                std::fs::write(&p, text).unwrap_or_else(|e| panic!("{e}"));
                p
            },
            expect: &["image 0", "limit"],
        },
        Case {
            name: "truncated JPEG texture",
            write: |d| {
                let rgb: Vec<u8> = (0..64 * 64 * 3).map(|i| (i * 37 % 251) as u8).collect();
                let mut jpeg = Vec::new();
                image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, 90)
                    .encode(&rgb, 64, 64, image::ExtendedColorType::Rgb8)
                    .unwrap_or_else(|e| panic!("{e}"));
                jpeg.truncate(jpeg.len() * 2 / 3);
                std::fs::write(d.join("cut.jpg"), jpeg).unwrap_or_else(|e| panic!("{e}"));
                textured(d, "cut.jpg")
            },
            expect: &["image 0", "truncated JPEG"],
        },
        Case {
            name: "accessor index above 2^32 (would wrap to a valid one)",
            write: |d| edited(d, |j, _| j["meshes"][0]["primitives"][0]["indices"] = json!(4_294_967_297u64)),
            expect: &["meshes[0].primitives[0].indices", "4294967297", "larger than"],
        },
        Case {
            name: "POSITION of unsigned bytes without KHR_mesh_quantization",
            write: |d| edited(d, |j, _| j["accessors"][0]["componentType"] = json!(5121)),
            expect: &["POSITION", "float", "KHR_mesh_quantization"],
        },
        Case {
            // Found by fuzz/gltf: gltf-json's own validation indexed it and panicked.
            name: "POSITION accessor index out of range",
            write: |d| edited(d, |j, _| j["meshes"][0]["primitives"][0]["attributes"]["POSITION"] = json!(5)),
            expect: &["meshes[0].primitives[0].attributes.POSITION", "accessor 5", "does not exist"],
        },
        Case {
            name: "vertex index out of range",
            write: |d| {
                edited(d, |_, bin| {
                    bin[38..40].copy_from_slice(&7u16.to_le_bytes());
                })
            },
            expect: &["meshes[0].primitives[0].indices", "index 7", "out of range for 3 vertices"],
        },
        Case {
            name: "accessor index out of range",
            write: |d| edited(d, |j, _| j["meshes"][0]["primitives"][0]["indices"] = json!(9)),
            expect: &["meshes[0].primitives[0].indices", "does not exist"],
        },
        Case {
            name: "accessor past buffer end",
            write: |d| edited(d, |j, _| j["accessors"][0]["count"] = json!(4)),
            expect: &["accessors[0]", "past the end of bufferView 0"],
        },
        Case {
            name: "buffer shorter than declared",
            write: |d| edited(d, |j, _| j["buffers"][0]["byteLength"] = json!(4096)),
            expect: &["buffers[0]", "byteLength 4096", "only 44 bytes"],
        },
        Case {
            name: "buffer view past buffer end",
            write: |d| edited(d, |j, _| j["bufferViews"][1]["byteLength"] = json!(600)),
            expect: &["bufferViews[1]", "past the end of buffer 0"],
        },
        Case {
            name: "NaN position",
            write: |d| {
                edited(d, |_, bin| {
                    bin[12..16].copy_from_slice(&f32::NAN.to_le_bytes());
                })
            },
            expect: &["vertex 1", "non-finite position"],
        },
        Case {
            name: "infinite position",
            write: |d| {
                edited(d, |_, bin| {
                    bin[32..36].copy_from_slice(&f32::INFINITY.to_le_bytes());
                })
            },
            expect: &["vertex 2", "non-finite position"],
        },
        Case {
            name: "absurd accessor count",
            write: |d| edited(d, |j, _| j["accessors"][0]["count"] = json!(4_000_000_000u64)),
            expect: &["accessors[0]", "4000000000 elements", "past the end"],
        },
        Case {
            name: "absurd sparse-only accessor",
            write: |d| {
                edited(d, |j, _| {
                    j["accessors"][0] = json!({
                        "componentType": 5126, "count": 3_000_000_000u64, "type": "VEC3", "min": [0, 0, 0], "max": [1, 1, 0],
                        "sparse": {"count": 1, "indices": {"bufferView": 1, "componentType": 5123}, "values": {"bufferView": 0}}
                    });
                })
            },
            expect: &["accessors[0]", "refusing to allocate"],
        },
        Case {
            name: "unsupported required extension",
            write: |d| {
                edited(d, |j, _| {
                    j["extensionsUsed"] = json!(["KHR_draco_mesh_compression"]);
                    j["extensionsRequired"] = json!(["KHR_draco_mesh_compression"]);
                })
            },
            expect: &["KHR_draco_mesh_compression", "not supported"],
        },
        Case {
            name: "empty scene",
            write: |d| {
                let p = d.join("empty.gltf");
                std::fs::write(&p, br#"{"asset": {"version": "2.0"}, "scenes": [{"nodes": []}], "scene": 0}"#)
                    .unwrap_or_else(|e| panic!("{e}"));
                p
            },
            expect: &["empty"],
        },
        Case {
            name: "node cycle",
            write: |d| {
                edited(d, |j, _| {
                    j["nodes"] = json!([{"mesh": 0, "children": [1]}, {"children": [0]}]);
                })
            },
            expect: &["nodes[", "cycle"],
        },
        Case {
            name: "unknown format",
            write: |d| {
                let p = d.join("scene.fbx");
                std::fs::write(&p, b"Kaydara FBX Binary").unwrap_or_else(|e| panic!("{e}"));
                p
            },
            expect: &["unknown scene format"],
        },
        Case {
            name: "missing scene file",
            write: |d| d.join("does-not-exist.glb"),
            expect: &["does-not-exist.glb", "cannot read"],
        },
        Case {
            name: "obj missing mtl",
            write: |d| obj(d, "mtllib scene.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl a\nf 1 2 3\n", None),
            expect: &["scene.mtl", "cannot read"],
        },
        Case {
            name: "obj missing texture",
            write: |d| {
                obj(
                    d,
                    "mtllib scene.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nusemtl a\nf 1/1 2/2 3/3\n",
                    Some("newmtl a\nmap_Kd nothere.jpg\n"),
                )
            },
            expect: &["nothere.jpg", "cannot read"],
        },
        Case {
            name: "obj face index out of range",
            write: |d| obj(d, "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n", None),
            expect: &["OBJ parse error", "out of bounds"],
        },
        Case {
            name: "obj garbage number",
            write: |d| obj(d, "v 0 zero 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", None),
            expect: &["OBJ parse error"],
        },
        Case {
            name: "obj NaN vertex",
            write: |d| obj(d, "v 0 0 0\nv NaN 0 0\nv 0 1 0\nf 1 2 3\n", None),
            expect: &["non-finite position"],
        },
        Case { name: "obj with no faces", write: |d| obj(d, "v 0 0 0\nv 1 0 0\n", None), expect: &["empty"] },
        // Special files (and links to them) are refused before anything is read: read, they
        // would never end.
        Case {
            name: "gltf buffer is a link to /dev/zero",
            write: |d| {
                let (json, bin) = triangle();
                let p = write_gltf(d, &json, &bin);
                std::fs::remove_file(d.join("tri.bin")).unwrap_or_else(|e| panic!("{e}"));
                zero_link(&d.join("tri.bin"));
                p
            },
            expect: &["tri.bin", "not a regular file"],
        },
        Case {
            name: "gltf texture is a link to /dev/zero",
            write: |d| {
                let p = textured(d, "zero.png");
                zero_link(&d.join("zero.png"));
                p
            },
            expect: &["zero.png", "not a regular file"],
        },
        Case {
            name: "obj mtllib is a link to /dev/zero",
            write: |d| {
                let p = obj(d, "mtllib zero.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl a\nf 1 2 3\n", None);
                zero_link(&d.join("zero.mtl"));
                p
            },
            expect: &["zero.mtl", "not a regular file"],
        },
        Case {
            name: "obj texture is a link to /dev/zero",
            write: |d| {
                let p = obj(
                    d,
                    "mtllib scene.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nusemtl a\nf 1/1 2/2 3/3\n",
                    Some("newmtl a\nmap_Kd zero.jpg\n"),
                );
                zero_link(&d.join("zero.jpg"));
                p
            },
            expect: &["zero.jpg", "not a regular file"],
        },
        Case {
            name: "scene file is a link to /dev/zero",
            write: |d| {
                let p = d.join("zero.glb");
                zero_link(&p);
                p
            },
            expect: &["zero.glb", "not a regular file"],
        },
    ]
}

fn zero_link(at: &Path) {
    std::os::unix::fs::symlink("/dev/zero", at).unwrap_or_else(|e| panic!("{}: {e}", at.display()));
}
