//! Pictures: matches between a pair of images (inliers green, rejected matches red) and a
//! retrieval strip per query (the query, then its top-k candidates framed green when correct).

use ref_features::RgbImage;
use ref_figures::{Figure, draw_text, png_element, text_element, text_width_px};
use ref_match::Correspondence;
use tiny_skia::{Color, IntSize, Paint, PathBuilder, Pixmap, PixmapPaint, Rect, Stroke, Transform};

use crate::EvalError;

const TEXT: f32 = 2.0;
const BAND: u32 = 34;

fn to_pixmap(img: &RgbImage) -> Result<Pixmap, EvalError> {
    let rgba: Vec<u8> = img.data.chunks_exact(3).flat_map(|p| [p[0], p[1], p[2], 255]).collect();
    let size = IntSize::from_wh(img.width, img.height).ok_or_else(|| EvalError::Config("empty image".into()))?;
    Pixmap::from_vec(rgba, size).ok_or_else(|| EvalError::Config("image size".into()))
}

fn encode(pm: &Pixmap) -> Result<Vec<u8>, EvalError> {
    let rgb: Vec<u8> = pm.data().chunks_exact(4).flat_map(|p| [p[0], p[1], p[2]]).collect();
    ref_dataset_format::image::encode_png_rgb8(&rgb, pm.width(), pm.height()).map_err(EvalError::Config)
}

/// Box-downscales by an integer factor.
pub fn downscale(img: &RgbImage, factor: u32) -> RgbImage {
    let f = factor.max(1);
    let (w, h) = ((img.width / f).max(1), (img.height / f).max(1));
    let mut data = Vec::with_capacity((w * h * 3) as usize);
    for y in 0..h {
        for x in 0..w {
            let mut acc = [0u32; 3];
            let mut n = 0;
            for yy in y * f..((y + 1) * f).min(img.height) {
                for xx in x * f..((x + 1) * f).min(img.width) {
                    let p = img.pixel(xx, yy);
                    for c in 0..3 {
                        acc[c] += p[c] as u32;
                    }
                    n += 1;
                }
            }
            data.extend(acc.map(|a| ((a + n / 2) / n.max(1)) as u8));
        }
    }
    RgbImage { width: w, height: h, data }
}

fn frame(pm: &mut Pixmap, x: f32, y: f32, w: f32, h: f32, rgb: [u8; 3], width: f32) {
    if let Some(r) = Rect::from_xywh(x, y, w, h) {
        let mut p = Paint::default();
        p.set_color_rgba8(rgb[0], rgb[1], rgb[2], 255);
        pm.stroke_path(
            &PathBuilder::from_rect(r),
            &p,
            &Stroke { width, ..Stroke::default() },
            Transform::identity(),
            None,
        );
    }
}

/// The two images side by side under a title band, with a line per correspondence: green for
/// RANSAC inliers, red for the others (at most `max_outliers` of them, drawn faint). A figure:
/// the images embedded as PNG under vector lines and a text title, so the SVG and PDF stay
/// sharp at any zoom; its PNG (at one pixel per unit) shows each image pixel as one pixel.
pub fn match_picture(
    a: &RgbImage,
    b: &RgbImage,
    corr: &[Correspondence],
    inliers: &[u32],
    title: &str,
    max_outliers: usize,
) -> Result<Figure, EvalError> {
    use std::fmt::Write as _;
    let (w, h) = (a.width + b.width + 10, a.height.max(b.height) + BAND);
    let bx = (a.width + 10) as f32;
    let mut svg = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\">\n\
         <rect width=\"{w}\" height=\"{h}\" fill=\"white\"/>\n"
    );
    for (img, x) in [(a, 0.0), (b, bx)] {
        let png =
            ref_dataset_format::image::encode_png_rgb8(&img.data, img.width, img.height).map_err(EvalError::Config)?;
        let _ = writeln!(svg, "{}", png_element(x, BAND as f32, img.width, img.height, &png));
    }
    // The title shrinks (to half size at most) to fit a narrow picture.
    let fit = (w as f32 - 16.0) / text_width_px(title, TEXT).max(1.0);
    let scale = TEXT * fit.clamp(0.5, 1.0);
    let _ = writeln!(svg, "{}", text_element(8.0, 10.0 + (TEXT - scale) * 3.5, title, scale, [20, 20, 20]));
    let mut is_in = vec![false; corr.len()];
    for &i in inliers {
        if let Some(v) = is_in.get_mut(i as usize) {
            *v = true;
        }
    }
    // Pixel-index keypoints: the centre of pixel (0, 0) is drawn at (0.5, 0.5).
    let line = |svg: &mut String, c: &Correspondence| {
        let (x1, y1) = (c.a[0] as f32 + 0.5, c.a[1] as f32 + 0.5 + BAND as f32);
        let (x2, y2) = (c.b[0] as f32 + 0.5 + bx, c.b[1] as f32 + 0.5 + BAND as f32);
        let _ = writeln!(svg, "<line x1=\"{x1}\" y1=\"{y1}\" x2=\"{x2}\" y2=\"{y2}\"/>");
    };
    svg.push_str("<g stroke=\"rgb(220,30,30)\" stroke-opacity=\"0.35\" stroke-width=\"1\">\n");
    for (c, _) in corr.iter().zip(&is_in).filter(|(_, i)| !**i).take(max_outliers) {
        line(&mut svg, c);
    }
    svg.push_str("</g>\n<g stroke=\"rgb(20,200,40)\" stroke-opacity=\"0.86\" stroke-width=\"1.5\">\n");
    for (c, _) in corr.iter().zip(&is_in).filter(|(_, i)| **i) {
        line(&mut svg, c);
    }
    svg.push_str("</g>\n</svg>\n");
    Ok(Figure { svg })
}

/// Writes a figure of an image picture as `<stem>.svg`, `.pdf` and `.png` (one pixel per unit).
fn write_picture(figure: &Figure, stem: &std::path::Path) -> Result<(), EvalError> {
    for (ext, bytes) in figure.files_at(1.0).map_err(|e| EvalError::Config(e.to_string()))? {
        crate::report::write_atomic(&stem.with_extension(ext), &bytes)?;
    }
    Ok(())
}

/// One candidate of a retrieval strip.
#[derive(Debug, Clone)]
pub struct StripItem {
    pub image: RgbImage,
    pub label: String,
    pub correct: bool,
}

/// The query and its candidates as thumbnails (downscaled by `factor`), candidates framed
/// green when correct and red otherwise, each labelled.
pub fn retrieval_strip(
    query: &RgbImage,
    query_label: &str,
    items: &[StripItem],
    factor: u32,
) -> Result<Vec<u8>, EvalError> {
    let q = downscale(query, factor);
    let thumbs: Vec<RgbImage> = items.iter().map(|i| downscale(&i.image, factor)).collect();
    let tw = thumbs.iter().map(|t| t.width).chain([q.width]).max().unwrap_or(1);
    let th = thumbs.iter().map(|t| t.height).chain([q.height]).max().unwrap_or(1);
    let gap = 14;
    let label_h = 2 * 7 * TEXT as u32 + 12;
    let w = (tw + gap) * (items.len() as u32 + 1) + gap;
    let h = th + label_h + 2 * gap;
    let mut pm = Pixmap::new(w, h).ok_or_else(|| EvalError::Config("strip size".into()))?;
    pm.fill(Color::WHITE);
    let put = |pm: &mut Pixmap, k: u32, img: &RgbImage| -> Result<(f32, f32), EvalError> {
        let x = gap + k * (tw + gap) + (if k == 0 { 0 } else { gap / 2 });
        let p = to_pixmap(img)?;
        pm.draw_pixmap(x as i32, gap as i32, p.as_ref(), &PixmapPaint::default(), Transform::identity(), None);
        Ok((x as f32, gap as f32))
    };
    let (x, y) = put(&mut pm, 0, &q)?;
    frame(&mut pm, x - 2.0, y - 2.0, q.width as f32 + 4.0, q.height as f32 + 4.0, [40, 40, 40], 3.0);
    draw_label(&mut pm, x, y + th as f32 + 8.0, query_label, tw as f32);
    for (k, (item, t)) in items.iter().zip(&thumbs).enumerate() {
        let (x, y) = put(&mut pm, k as u32 + 1, t)?;
        let rgb = if item.correct { [20, 170, 40] } else { [210, 30, 30] };
        frame(&mut pm, x - 3.0, y - 3.0, t.width as f32 + 6.0, t.height as f32 + 6.0, rgb, 5.0);
        draw_label(&mut pm, x, y + th as f32 + 8.0, &item.label, tw as f32);
    }
    encode(&pm)
}

/// Up to two lines of label text, broken at the last space, within `width`.
fn draw_label(pm: &mut Pixmap, x: f32, y: f32, text: &str, width: f32) {
    let fits = |s: &str| text_width_px(s, TEXT) <= width;
    let (l1, l2) = match text.rsplit_once(' ') {
        Some((a, b)) if !fits(text) => (a.to_string(), b.to_string()),
        _ => (text.to_string(), String::new()),
    };
    // Lines wider than the thumbnail shrink to fit (to half size at most).
    let scale = |l: &str| TEXT * (width / text_width_px(l, TEXT).max(1.0)).clamp(0.5, 1.0);
    draw_text(pm, x, y, &l1, scale(&l1), [20, 20, 20]);
    draw_text(pm, x, y + 7.0 * TEXT + 4.0, &l2, scale(&l2), [20, 20, 20]);
}

/// Match pictures and retrieval strips of the queries `queries` (image_index) for one
/// method's results: `<dir>/strips/query<q>_<yaw>.png` (the top `strip_k` candidates, green
/// when correct) and `<dir>/matches/query<q>_<camera>_<ref>.{svg,pdf,png}` (the matches with
/// the true reference and, when another was retrieved, with that one).
#[allow(clippy::too_many_arguments)]
pub fn draw_queries(
    bench: &crate::protocol::Benchmark,
    spec: &crate::MethodSpec<'_>,
    cache: &crate::cache::FeatureCache,
    cfg: &crate::EvalConfig,
    result: &crate::EvalResult,
    dir: &std::path::Path,
    queries: &[u32],
    strip_k: usize,
) -> Result<(), EvalError> {
    use crate::cache::read_image;
    use crate::report::write_atomic;
    for &qi in queries {
        let q = bench
            .queries
            .iter()
            .find(|q| q.image.image_index == qi)
            .ok_or_else(|| EvalError::Config(format!("--viz: no query with image_index {qi}")))?;
        let qimg = read_image(&bench.root.join(&q.image.path))?;
        for r in result.retrievals.iter().filter(|r| r.query_index == qi) {
            let yaw = r.yaw_deg.map_or("pooled".to_string(), |y| format!("yaw{y}"));
            let mut items = Vec::new();
            for (cam, idx, inl) in r.top.iter().take(strip_k) {
                let img = bench
                    .angles
                    .iter()
                    .flat_map(|a| a.references.iter())
                    .find(|i| &i.camera == cam && i.image_index == *idx)
                    .ok_or_else(|| EvalError::Config(format!("candidate image {cam} {idx} is not in the benchmark")))?;
                items.push(StripItem {
                    image: read_image(&bench.root.join(&img.path))?,
                    label: format!("{idx}: {inl} inliers"),
                    correct: idx.abs_diff(qi) <= cfg.index_tolerance,
                });
            }
            let strip = retrieval_strip(&qimg, &format!("query {qi}, {yaw}"), &items, 4)?;
            write_atomic(&dir.join("strips").join(format!("query{qi:05}_{yaw}.png")), &strip)?;
            // Matches with the true reference and with the retrieved one.
            let angle = r.yaw_deg.and_then(|y| bench.angles.iter().find(|a| a.yaw_deg == y));
            let mut shown = vec![q.truth.true_reference];
            if let Some(top) = r.top.first().map(|t| t.1)
                && top != q.truth.true_reference
            {
                shown.push(top);
            }
            for idx in shown {
                let Some(img) = angle.and_then(|a| a.references.iter().find(|i| i.image_index == idx)) else {
                    continue;
                };
                let (qf, rf) = (spec.features(cache, bench, &q.image)?, spec.features(cache, bench, img)?);
                let qf = spec.query_features(&qf, r.yaw_deg)?;
                let parts: Vec<_> = qf.iter().zip(&rf).collect();
                let pr = spec.score(&parts, &q.image.path, &img.path, cfg, true)?;
                let inl = pr.verification.as_ref().map(|v| v.inliers.clone()).unwrap_or_default();
                let title = format!(
                    "{}: query {qi} vs {} {idx}, {} inliers of {} matches",
                    spec.name, img.camera, pr.inliers, pr.matches
                );
                let pic = match_picture(
                    &qimg,
                    &read_image(&bench.root.join(&img.path))?,
                    &pr.correspondences,
                    &inl,
                    &title,
                    300,
                )?;
                write_picture(&pic, &dir.join("matches").join(format!("query{qi:05}_{}_{idx:05}", img.camera)))?;
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn noise(w: u32, h: u32, seed: u32) -> RgbImage {
        let data = (0..w * h * 3).map(|i| (i.wrapping_mul(2_654_435_761).wrapping_add(seed) >> 13) as u8).collect();
        RgbImage { width: w, height: h, data }
    }

    #[test]
    fn a_match_picture_is_vector_lines_over_the_exact_images() {
        let (a, b) = (noise(40, 30, 1), noise(36, 30, 2));
        let corr = [
            Correspondence { a: [3.0, 4.0], b: [10.0, 12.0] },
            Correspondence { a: [20.0, 9.0], b: [5.0, 25.0] },
            Correspondence { a: [30.0, 28.0], b: [1.0, 1.0] },
        ];
        let fig = match_picture(&a, &b, &corr, &[0, 2], "sift: <3> & more", 300).unwrap_or_else(|e| panic!("{e}"));
        // Vector: one line element per correspondence, grouped by inlier, the title as text.
        assert_eq!(fig.svg.matches("<line ").count(), 3);
        assert!(fig.svg.contains(">sift: &lt;3&gt; &amp; more</text>"), "{}", fig.svg);
        assert_eq!(fig.svg.matches("data:image/png;base64,").count(), 2);
        // The PNG at one pixel per unit shows the images' own pixels where no line crosses.
        let (w, h, px) = ref_dataset_format::image::decode_rgb8(&fig.png(1.0).unwrap_or_else(|e| panic!("{e}")))
            .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((w, h), (40 + 36 + 10, 30 + BAND));
        let at = |x: u32, y: u32| px[((y * w + x) * 3) as usize..][..3].to_vec();
        // A pixel no line passes near: image a's corner, image b's bottom right.
        assert_eq!(at(0, BAND + 29), a.pixel(0, 29).to_vec());
        assert_eq!(at(50 + 35, BAND + 29), b.pixel(35, 29).to_vec());
        // Negative control: the gap between the images is white, not an image.
        assert_eq!(at(42, BAND + 29), vec![255, 255, 255]);
        let pdf = fig.pdf().unwrap_or_else(|e| panic!("{e}"));
        assert!(pdf.starts_with(b"%PDF") && pdf.windows(13).any(|w| w == b"/Subtype /Ima"), "images in the PDF");
        // Same inputs, same bytes.
        let again = match_picture(&a, &b, &corr, &[0, 2], "sift: <3> & more", 300).unwrap_or_else(|e| panic!("{e}"));
        let (x, y) = (again.files_at(1.0).unwrap_or_default(), fig.files_at(1.0).unwrap_or_default());
        assert_eq!(x.len(), 3);
        for ((ext, a), (_, b)) in x.iter().zip(&y) {
            assert!(a == b, "{ext} differs between runs");
        }
    }
}
