//! What a simulated participant fills in, and how long it reads a page.
//! Every draw comes from its own ChaCha stream, keyed by (run seed,
//! participant, step), so an answer does not depend on how many requests
//! failed before it: after a crash the participant repeats exactly the
//! answer it sent, which the server accepts as harmless if it was stored.

use std::time::Duration;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::html::Form;
use super::pilot::LearnerQuestion;
use crate::study::journey::CONTROL_CORRECT;

/// A step, as its form's action names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum StepKind {
    Consent,
    Instructions,
    Training(usize),
    Test(usize),
    Control,
    Demographics,
}

impl StepKind {
    /// The step of a form posting to `/s/{token}/…`.
    pub fn from_action(action: &str, token: &str) -> Option<StepKind> {
        let path = action.split(['?', '#']).next().unwrap_or(action);
        let rest = path.strip_prefix(&format!("/s/{token}/"))?;
        let indexed = |prefix: &str| rest.strip_prefix(prefix).and_then(|k| k.parse().ok());
        Some(match rest {
            "consent" => StepKind::Consent,
            "instructions" => StepKind::Instructions,
            "control" => StepKind::Control,
            "about-you" => StepKind::Demographics,
            _ => {
                if let Some(k) = indexed("training/") {
                    StepKind::Training(k)
                } else if let Some(k) = indexed("test/") {
                    StepKind::Test(k)
                } else {
                    return None;
                }
            }
        })
    }

    /// The name used in acknowledgements (and by the server's step kinds).
    pub fn name(self) -> &'static str {
        match self {
            StepKind::Consent => "consent",
            StepKind::Instructions => "instructions",
            StepKind::Training(_) => "training",
            StepKind::Test(_) => "test",
            StepKind::Control => "control",
            StepKind::Demographics => "demographics",
        }
    }

    /// The position within training or test; 0 for the single steps.
    pub fn index(self) -> usize {
        match self {
            StepKind::Training(k) | StepKind::Test(k) => k,
            _ => 0,
        }
    }

    fn stream(self) -> u64 {
        match self {
            StepKind::Consent => 1,
            StepKind::Instructions => 2,
            StepKind::Control => 3,
            StepKind::Demographics => 4,
            StepKind::Training(k) => 1_000 + k as u64,
            StepKind::Test(k) => 100_000 + k as u64,
        }
    }
}

/// Offset of the pause streams from the answer streams.
const PAUSE_STREAMS: u64 = 1 << 40;

/// SplitMix64's finaliser: decorrelates neighbouring seeds.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// One participant's source of answers and pauses.
#[derive(Debug, Clone, Copy)]
pub struct Answerer {
    key: u64,
}

/// How a test question is answered.
pub enum TestAnswer<'a> {
    /// Uniformly among the offered choices and confidences.
    Random,
    /// As the learner of a user model would.
    Learner(&'a LearnerQuestion),
}

impl Answerer {
    pub fn new(seed: u64, participant: u64) -> Answerer {
        Answerer {
            key: mix(seed ^ mix(participant)),
        }
    }

    fn rng(&self, stream: u64) -> ChaCha8Rng {
        let mut r = ChaCha8Rng::seed_from_u64(self.key);
        r.set_stream(stream);
        r
    }

    /// Training replays: none mostly, sometimes one or two.
    pub fn replays(&self, step: StepKind) -> u32 {
        let u: f64 = self.rng(step.stream()).random();
        match u {
            u if u < 0.6 => 0,
            u if u < 0.9 => 1,
            _ => 2,
        }
    }

    /// The fields to post for `step`'s form (the nonce and every other
    /// hidden input as the page gave them, then the answer).
    pub fn fields(
        &self,
        step: StepKind,
        form: &Form,
        test: TestAnswer<'_>,
    ) -> Result<Vec<(String, String)>, String> {
        let mut rng = self.rng(step.stream());
        let mut fields: Vec<(String, String)> = form
            .inputs
            .iter()
            .filter(|i| i.kind == "hidden")
            .map(|i| (i.name.clone(), i.value.clone().unwrap_or_default()))
            .collect();
        let set = |fields: &mut Vec<(String, String)>, name: &str, value: String| match fields
            .iter_mut()
            .find(|(k, _)| k == name)
        {
            Some(f) => f.1 = value,
            None => fields.push((name.to_string(), value)),
        };
        let pick = |rng: &mut ChaCha8Rng, name: &str| -> Result<String, String> {
            let values = form.radio_values(name);
            if values.is_empty() {
                return Err(format!("the form {} offers no {name:?}", form.action));
            }
            Ok(values[rng.random_range(0..values.len())].to_string())
        };
        match step {
            StepKind::Consent | StepKind::Instructions => {}
            StepKind::Training(_) => {
                set(&mut fields, "replays", self.replays(step).to_string());
            }
            StepKind::Test(_) => {
                let (choice, confidence) = match test {
                    TestAnswer::Random => {
                        (pick(&mut rng, "choice")?, pick(&mut rng, "confidence")?)
                    }
                    TestAnswer::Learner(q) => {
                        let p = q.draw(rng.random::<f64>());
                        (p.to_string(), q.confidence[p].to_string())
                    }
                };
                for (name, value) in [("choice", &choice), ("confidence", &confidence)] {
                    if !form.radio_values(name).contains(&value.as_str()) {
                        return Err(format!(
                            "the form {} does not offer {name} {value}",
                            form.action
                        ));
                    }
                }
                set(&mut fields, "choice", choice);
                set(&mut fields, "confidence", confidence);
            }
            StepKind::Control => {
                // Simulated participants are attentive: each answers the
                // control question correctly.
                if !form.radio_values("choice").contains(&CONTROL_CORRECT) {
                    return Err(format!(
                        "the control question {} does not offer {CONTROL_CORRECT:?}",
                        form.action
                    ));
                }
                set(&mut fields, "choice", CONTROL_CORRECT.to_string());
            }
            StepKind::Demographics => {
                let bound = |v: Option<&String>, default: u32| {
                    v.and_then(|s| s.parse::<u32>().ok()).unwrap_or(default)
                };
                let age = form.input("age");
                let lo = bound(age.and_then(|a| a.min.as_ref()), 18).max(18);
                let hi = bound(age.and_then(|a| a.max.as_ref()), 120).min(70).max(lo);
                set(&mut fields, "age", rng.random_range(lo..=hi).to_string());
                set(&mut fields, "gender", pick(&mut rng, "gender")?);
            }
        }
        // Any other required field a browser would not let pass empty.
        for input in form.inputs.iter().filter(|i| i.required) {
            if fields.iter().any(|(k, _)| *k == input.name) {
                continue;
            }
            match input.kind.as_str() {
                "checkbox" => {
                    let v = input.value.clone().unwrap_or_else(|| "on".into());
                    fields.push((input.name.clone(), v));
                }
                "radio" => {
                    let v = pick(&mut rng, &input.name)?;
                    fields.push((input.name.clone(), v));
                }
                other => {
                    return Err(format!(
                        "the form {} requires {:?} ({other}), which a simulated participant cannot fill in",
                        form.action, input.name
                    ));
                }
            }
        }
        Ok(fields)
    }

    /// How long a person reads `step`'s page before submitting: log-normal
    /// around a median per step (σ = 0.5 in log space), training pages
    /// longer by 5 s per replay (an animation lasts 5 s), times `pace`.
    pub fn pause(&self, step: StepKind, pace: f64) -> Duration {
        let median = match step {
            StepKind::Consent => 8.0,
            StepKind::Instructions => 25.0,
            StepKind::Training(_) => 8.0 + 5.0 * f64::from(self.replays(step)),
            StepKind::Test(_) => 15.0,
            StepKind::Control => 5.0,
            StepKind::Demographics => 8.0,
        };
        let mut rng = self.rng(step.stream() + PAUSE_STREAMS);
        // Box–Muller: a standard normal from two uniforms.
        let u1: f64 = 1.0 - rng.random::<f64>();
        let u2: f64 = rng.random();
        let z = (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
        let seconds = median * (0.5 * z).exp() * pace;
        Duration::from_secs_f64(seconds.clamp(0.0, 600.0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::simulate::html::{Page, read_page};

    fn form(html: &str) -> Form {
        match read_page(html) {
            Page::Step(f) => f,
            other => panic!("{other:?}"),
        }
    }

    const TEST: &str = r#"<form method="post" action="/s/T/test/3">
<input type="hidden" name="nonce" value="N1"><input type="hidden" name="replays" value="0">
<input type="radio" name="choice" value="0" required><input type="radio" name="choice" value="1" required>
<input type="radio" name="choice" value="2" required><input type="radio" name="choice" value="3" required>
<input type="radio" name="confidence" value="1" required><input type="radio" name="confidence" value="2" required>
<input type="radio" name="confidence" value="3" required><input type="radio" name="confidence" value="4" required>
<input type="radio" name="confidence" value="5" required></form>"#;

    fn value<'a>(fields: &'a [(String, String)], name: &str) -> &'a str {
        &fields.iter().find(|(k, _)| k == name).unwrap().1
    }

    #[test]
    fn actions_name_their_steps() {
        let t = "tok";
        assert_eq!(
            StepKind::from_action("/s/tok/consent", t),
            Some(StepKind::Consent)
        );
        assert_eq!(
            StepKind::from_action("/s/tok/training/4", t),
            Some(StepKind::Training(4))
        );
        assert_eq!(
            StepKind::from_action("/s/tok/test/0", t),
            Some(StepKind::Test(0))
        );
        assert_eq!(
            StepKind::from_action("/s/tok/about-you", t),
            Some(StepKind::Demographics)
        );
        assert_eq!(StepKind::from_action("/s/other/consent", t), None);
        assert_eq!(StepKind::from_action("/s/tok/test/x", t), None);
        assert_eq!(StepKind::from_action("/s/tok/elsewhere", t), None);
    }

    #[test]
    fn answers_are_repeatable_per_step_and_differ_between_participants() {
        let f = form(TEST);
        let a = Answerer::new(7, 1);
        let first = a.fields(StepKind::Test(3), &f, TestAnswer::Random).unwrap();
        assert_eq!(
            first,
            a.fields(StepKind::Test(3), &f, TestAnswer::Random).unwrap()
        );
        assert_eq!(value(&first, "nonce"), "N1");
        // Over 200 participants every choice and confidence appears.
        let mut choices = [0; 4];
        let mut confidences = [0; 5];
        for p in 0..200 {
            let fields = Answerer::new(7, p)
                .fields(StepKind::Test(3), &f, TestAnswer::Random)
                .unwrap();
            choices[value(&fields, "choice").parse::<usize>().unwrap()] += 1;
            confidences[value(&fields, "confidence").parse::<usize>().unwrap() - 1] += 1;
        }
        assert!(choices.iter().all(|&n| n > 20), "{choices:?}");
        assert!(confidences.iter().all(|&n| n > 15), "{confidences:?}");
    }

    #[test]
    fn a_learner_answers_from_its_distribution_with_its_confidence() {
        let f = form(TEST);
        let q = LearnerQuestion {
            choice: [0.0, 0.0, 1.0, 0.0],
            confidence: [1, 1, 5, 1],
            correct: 2,
        };
        for p in 0..50 {
            let fields = Answerer::new(3, p)
                .fields(StepKind::Test(3), &f, TestAnswer::Learner(&q))
                .unwrap();
            assert_eq!(
                (value(&fields, "choice"), value(&fields, "confidence")),
                ("2", "5")
            );
        }
    }

    #[test]
    fn consent_control_demographics_and_training_are_filled_as_a_person_would() {
        let a = Answerer::new(1, 2);
        let consent = form(
            r#"<form method="post" action="/s/T/consent"><input type="hidden" name="nonce" value="N">
<input type="checkbox" name="agree" value="yes" required></form>"#,
        );
        let fields = a
            .fields(StepKind::Consent, &consent, TestAnswer::Random)
            .unwrap();
        assert_eq!(value(&fields, "agree"), "yes");
        let control = form(
            r#"<form method="post" action="/s/T/control"><input type="hidden" name="nonce" value="N">
<input type="radio" name="choice" value="follow-or-overtake" required>
<input type="radio" name="choice" value="merge-or-forward" required></form>"#,
        );
        let fields = a
            .fields(StepKind::Control, &control, TestAnswer::Random)
            .unwrap();
        assert_eq!(value(&fields, "choice"), CONTROL_CORRECT);
        let about = form(
            r#"<form method="post" action="/s/T/about-you"><input type="hidden" name="nonce" value="N">
<input type="number" name="age" min="18" max="120" required>
<input type="radio" name="gender" value="female" required><input type="radio" name="gender" value="male" required></form>"#,
        );
        let fields = a
            .fields(StepKind::Demographics, &about, TestAnswer::Random)
            .unwrap();
        let age: u32 = value(&fields, "age").parse().unwrap();
        assert!((18..=70).contains(&age));
        assert!(["female", "male"].contains(&value(&fields, "gender")));
        let training = form(
            r#"<form method="post" action="/s/T/training/0"><input type="hidden" name="nonce" value="N">
<input type="hidden" name="replays" value="0"></form>"#,
        );
        let fields = a
            .fields(StepKind::Training(0), &training, TestAnswer::Random)
            .unwrap();
        assert_eq!(
            value(&fields, "replays"),
            a.replays(StepKind::Training(0)).to_string()
        );
        // A required field the simulator does not know is an error, not a guess.
        let odd = form(
            r#"<form method="post" action="/s/T/instructions"><input name="essay" required></form>"#,
        );
        let e = a
            .fields(StepKind::Instructions, &odd, TestAnswer::Random)
            .unwrap_err();
        assert!(e.contains("essay"), "{e}");
    }

    #[test]
    fn pauses_scale_with_pace_and_training_pages_take_longer_with_replays() {
        let mut consent = Vec::new();
        let mut instructions = Vec::new();
        for p in 0..400 {
            let a = Answerer::new(5, p);
            consent.push(a.pause(StepKind::Consent, 1.0).as_secs_f64());
            instructions.push(a.pause(StepKind::Instructions, 1.0).as_secs_f64());
            let half = a.pause(StepKind::Test(1), 0.5).as_secs_f64();
            let full = a.pause(StepKind::Test(1), 1.0).as_secs_f64();
            assert!((full - 2.0 * half).abs() < 1e-6);
        }
        let median = |v: &mut Vec<f64>| {
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        // Medians near 8 s and 25 s (the log-normal's median is its scale).
        let (c, i) = (median(&mut consent), median(&mut instructions));
        assert!((6.5..9.5).contains(&c), "{c}");
        assert!((21.0..29.0).contains(&i), "{i}");
    }
}
