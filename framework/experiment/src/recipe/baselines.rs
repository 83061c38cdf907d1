//! Validation of the noisy-label baselines' keys (method §10) in a `[[methods]]` entry:
//! `alpha`, `beta`, `clip` (SCE), `mode`, `beta` (bootstrapping), `smoothing` (label
//! smoothing), `transition` and `anchor_epochs` (forward correction); each range-checked, each refused on a
//! loss that does not take it.

use super::error::Issues;
use super::raw::RawMethod;
use toml::Spanned;
use usn_core::loss::{
    BaselineLoss, Bootstrap, BootstrapMode, Forward, LabelSmoothing, LossKind, Sce, Transition,
};
use usn_core::params::clip;

/// Forward correction's CE epochs before `T` is estimated from anchors, by default.
pub(crate) const DEFAULT_ANCHOR_EPOCHS: usize = 10;

/// The most `anchor_epochs` a recipe may ask for.
pub(crate) const MAX_ANCHOR_EPOCHS: usize = 100_000;

/// A key's name, where it was given (if it was) and the losses that take it.
type KeyUse<'a> = (&'a str, Option<std::ops::Range<usize>>, &'a [LossKind]);

/// Report every baseline key given to a loss that does not take it (`alpha` is also USN's,
/// and is checked there for USN).
pub(crate) fn refuse_foreign_keys(
    v: &mut Issues<'_>,
    m: &RawMethod,
    loss: Option<LossKind>,
    loss_name: &str,
    key: &dyn Fn(&str) -> String,
) {
    use LossKind::*;
    let span = |s: &Option<Spanned<f64>>| s.as_ref().map(|s| s.span());
    let text = |s: &Option<Spanned<String>>| s.as_ref().map(|s| s.span());
    let keys: [KeyUse<'_>; 7] = [
        ("alpha", span(&m.alpha), &[Usn, Sce]),
        ("beta", span(&m.beta), &[Sce, Bootstrap]),
        ("clip", span(&m.clip), &[Sce]),
        ("mode", text(&m.mode), &[Bootstrap]),
        ("smoothing", span(&m.smoothing), &[LabelSmoothing]),
        ("transition", text(&m.transition), &[Forward]),
        (
            "anchor_epochs",
            m.anchor_epochs.as_ref().map(|s| s.span()),
            &[Forward],
        ),
    ];
    for (name, at, takes) in keys {
        let (Some(at), false) = (at, loss.is_some_and(|l| takes.contains(&l))) else {
            continue;
        };
        let losses: Vec<String> = takes.iter().map(|l| format!("\"{}\"", l.name())).collect();
        v.at(
            &at,
            key(name),
            format!(
                "`{name}` applies only to `loss = {}`, this method has `loss = \"{}\"`",
                losses.join("` or `loss = "),
                clip(loss_name)
            ),
        );
    }
}

/// A finite float in a range, reported when outside it; the default when absent.
fn number(
    v: &mut Issues<'_>,
    at: &Option<Spanned<f64>>,
    key: String,
    default: f64,
    ok: impl Fn(f64) -> bool,
    expected: &str,
) -> f64 {
    let Some(x) = at else {
        return default;
    };
    let value = *x.get_ref();
    if !(value.is_finite() && ok(value)) {
        v.at(&x.span(), key, format!("expected {expected}, got {value}"));
    }
    value
}

/// The baseline of a method whose `loss` is one of [`LossKind::BASELINES`], and the entries
/// its trial-key description gains (only methods with these losses have them, so that no
/// other method's key changes). Problems are reported into `v`; `None` when there is one.
pub(crate) fn baseline_of(
    v: &mut Issues<'_>,
    m: &RawMethod,
    kind: LossKind,
    loss_span: &std::ops::Range<usize>,
    key: &dyn Fn(&str) -> String,
) -> Option<(BaselineLoss, Vec<(&'static str, serde_json::Value)>)> {
    let start = v.list.len();
    let (loss, description) = match kind {
        LossKind::Sce => {
            let d = Sce::default();
            let alpha = number(
                v,
                &m.alpha,
                key("alpha"),
                d.alpha,
                |x| x >= 0.0,
                "SCE's α ≥ 0 (finite)",
            );
            let beta = number(
                v,
                &m.beta,
                key("beta"),
                d.beta,
                |x| x >= 0.0,
                "SCE's β ≥ 0 (finite)",
            );
            let clip_at = number(
                v,
                &m.clip,
                key("clip"),
                d.clip,
                |x| x < 0.0,
                "SCE's clip A < 0 (finite): the value ln 0 takes in the reverse cross-entropy",
            );
            if alpha == 0.0 && beta == 0.0 {
                let at = m.alpha.as_ref().map_or(loss_span.clone(), |a| a.span());
                v.at(
                    &at,
                    key("alpha"),
                    "expected α + β > 0: with both 0 the loss is 0",
                );
            }
            (
                BaselineLoss::Sce(Sce {
                    alpha,
                    beta,
                    clip: clip_at,
                }),
                vec![
                    ("alpha", alpha.into()),
                    ("beta", beta.into()),
                    ("clip", clip_at.into()),
                ],
            )
        }
        LossKind::Bootstrap => {
            let mode = match &m.mode {
                None => BootstrapMode::Soft,
                Some(s) => BootstrapMode::parse(s.get_ref()).unwrap_or_else(|| {
                    v.at(
                        &s.span(),
                        key("mode"),
                        format!(
                            "unknown bootstrapping mode `{}`; expected `soft` or `hard`",
                            clip(s.get_ref())
                        ),
                    );
                    BootstrapMode::Soft
                }),
            };
            let beta = number(
                v,
                &m.beta,
                key("beta"),
                mode.default_beta(),
                |x| (0.0..=1.0).contains(&x),
                "bootstrapping's β (the label's weight in the target) in [0, 1]",
            );
            (
                BaselineLoss::Bootstrap(Bootstrap { mode, beta }),
                vec![("mode", mode.name().into()), ("beta", beta.into())],
            )
        }
        LossKind::LabelSmoothing => {
            let smoothing = number(
                v,
                &m.smoothing,
                key("smoothing"),
                LabelSmoothing::default().smoothing,
                |x| (0.0..1.0).contains(&x),
                "the label smoothing ε_ls in [0, 1)",
            );
            (
                BaselineLoss::LabelSmoothing(LabelSmoothing { smoothing }),
                vec![("smoothing", smoothing.into())],
            )
        }
        LossKind::Forward => {
            let name = m
                .transition
                .as_ref()
                .map_or("noise-model", |t| t.get_ref().as_str());
            let at = m
                .transition
                .as_ref()
                .map_or(loss_span.clone(), |t| t.span());
            if let (Some(e), false) = (&m.anchor_epochs, name == "anchors") {
                v.at(
                    &e.span(),
                    key("anchor_epochs"),
                    "`anchor_epochs` applies only to `transition = \"anchors\"`",
                );
            }
            let warmup_epochs = m.anchor_epochs.as_ref().map_or(DEFAULT_ANCHOR_EPOCHS, |e| {
                let x = *e.get_ref();
                if name == "anchors" && !(1..=MAX_ANCHOR_EPOCHS as u64).contains(&x) {
                    v.at(
                        &e.span(),
                        key("anchor_epochs"),
                        format!("expected `anchor_epochs` in 1..={MAX_ANCHOR_EPOCHS}, got {x}"),
                    );
                }
                x as usize
            });
            let transition = match name {
                "noise-model" => Transition::NoiseModel,
                "anchors" => Transition::Anchors { warmup_epochs },
                other => {
                    v.at(
                        &at,
                        key("transition"),
                        format!(
                            "unknown transition matrix source `{}`; expected `noise-model` or \
                         `anchors`",
                            clip(other)
                        ),
                    );
                    Transition::NoiseModel
                }
            };
            let mut description = vec![("transition", name.into())];
            if let Transition::Anchors { warmup_epochs } = transition {
                description.push(("anchor_epochs", warmup_epochs.into()));
            }
            (BaselineLoss::Forward(Forward { transition }), description)
        }
        LossKind::Ce | LossKind::Gce | LossKind::Usn => {
            unreachable!("`{kind}` is not a noisy-label baseline")
        }
    };
    (v.list.len() == start).then_some((loss, description))
}

/// Why noise model `kind` states no transition matrix, for the message refusing
/// `transition = "noise-model"` with it.
pub(crate) fn why_no_matrix(kind: &str) -> &'static str {
    match kind {
        "state-dependent" => {
            "its flips depend on the state (method §2), so no single matrix T describes them"
        }
        "wasm" => {
            "a WebAssembly plugin states no matrix (an estimate for plugins is not implemented \
             in this version)"
        }
        "inverse-dynamics" => {
            "its labels come from a trained inverse-dynamics model, whose errors depend on the \
             frames"
        }
        _ => "it states no state-independent transition matrix",
    }
}
