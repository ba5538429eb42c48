//! A policy that drives: one trained learner, or several trained alike (other seeds of one
//! config) acting as one.
//!
//! Training seeds of one config fail in different places (on the generated validation worlds
//! with unseen obstacles most failed cases of one seed are reached by another), so a policy
//! made of several seeds can fail less often than any one of them. [`Combine`] says how their
//! proposals become the action: their mean, or the proposal the members' critics value most
//! (each member's target critics judge every member's proposal, as an ensemble of critics would).

use std::fmt;
use std::str::FromStr;

use crate::error::{Error, Result};
use crate::rl::config::Algorithm;
use crate::rl::learner::Learner;

/// How an ensemble's members' actions become one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Combine {
    /// The mean of the members' actions (per component).
    Mean,
    /// The member's action the members' critics value highest on average: one member's whole
    /// manoeuvre, never a blend of two that would go between them. The default: on the
    /// generated validation worlds with unseen obstacles it arrived more often than the mean
    /// for both ensembles measured (docs/generalist.md, "Ensembles of training seeds").
    #[default]
    Critic,
}

impl Combine {
    /// Every rule, as named on the command line.
    pub const ALL: [Combine; 2] = [Combine::Mean, Combine::Critic];

    /// The rule's name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Combine::Mean => "mean",
            Combine::Critic => "critic",
        }
    }
}

impl fmt::Display for Combine {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Combine {
    type Err = String;

    fn from_str(s: &str) -> std::result::Result<Self, String> {
        Combine::ALL.into_iter().find(|c| c.name() == s).ok_or_else(|| {
            let names: Vec<&str> = Combine::ALL.iter().map(|c| c.name()).collect();
            format!("unknown ensemble rule {s:?}: use one of {}", names.join(", "))
        })
    }
}

/// The policy a drive asks for actions: borrowed learners and the rule that combines them.
/// One member acts exactly as that learner does.
#[derive(Debug, Clone, Copy)]
pub struct Policy<'a> {
    members: &'a [Learner],
    combine: Combine,
}

impl<'a> Policy<'a> {
    /// The policy of one learner.
    pub fn single(learner: &'a Learner) -> Self {
        Self { members: std::slice::from_ref(learner), combine: Combine::default() }
    }

    /// Several learners acting as one by `combine`. They must be DDPG (or TD3) learners: a
    /// DQN-family ensemble would need a vote over its action table, which nothing here does.
    pub fn ensemble(members: &'a [Learner], combine: Combine) -> Result<Self> {
        if members.is_empty() {
            return Err(Error::Usage("an ensemble needs at least one policy".to_string()));
        }
        if members.len() > 1 && members.iter().any(|m| m.algorithm() != Algorithm::Ddpg) {
            return Err(Error::Usage(
                "an ensemble of several policies must be DDPG (or TD3) policies: pass DQN-family checkpoints one \
                 at a time"
                    .to_string(),
            ));
        }
        Ok(Self { members, combine })
    }

    /// How the members' actions become one (for one member, the default, unused).
    pub fn combine(&self) -> Combine {
        self.combine
    }

    /// Their algorithm (an ensemble's members share it).
    pub fn algorithm(&self) -> Algorithm {
        self.members[0].algorithm()
    }

    /// The deterministic action for one observation.
    pub fn act(&self, obs: &[f32]) -> Result<[f32; 2]> {
        if let [one] = self.members {
            let a = one.act(obs, 1)?;
            return Ok([a[0], a[1]]);
        }
        let proposals = self.members.iter().map(|m| m.act(obs, 1).map(|a| [a[0], a[1]])).collect::<Result<Vec<_>>>()?;
        match self.combine {
            Combine::Mean => Ok(mean(&proposals)),
            Combine::Critic => self.most_valued(obs, &proposals),
        }
    }

    /// [`Policy::act`] for `n` observations stored row-major (`n * 2` values back), as
    /// [`Learner::act`] takes them; one member acts on them all at once.
    pub fn act_many(&self, obs: &[f32], n: usize) -> Result<Vec<f32>> {
        if let [one] = self.members {
            return one.act(obs, n);
        }
        if n == 0 || !obs.len().is_multiple_of(n) {
            return Err(Error::internal(format!("act_many: {} observation values for {n} observations", obs.len())));
        }
        let mut out = Vec::with_capacity(2 * n);
        for row in obs.chunks_exact(obs.len() / n) {
            out.extend(self.act(row)?);
        }
        Ok(out)
    }

    /// The proposal with the highest mean value over the members' critics (the first of equals).
    fn most_valued(&self, obs: &[f32], proposals: &[[f32; 2]]) -> Result<[f32; 2]> {
        let n = proposals.len();
        let repeated: Vec<f32> = (0..n).flat_map(|_| obs.iter().copied()).collect();
        let actions: Vec<f32> = proposals.iter().flatten().copied().collect();
        let mut score = vec![0.0f64; n];
        for m in self.members {
            let agent = m.as_ddpg().ok_or_else(|| Error::internal("a critic ensemble of a non-DDPG learner"))?;
            for (s, q) in score.iter_mut().zip(agent.value(&repeated, &actions, n)?) {
                *s += f64::from(q);
            }
        }
        let best = (1..n).fold(0, |best, i| if score[i] > score[best] { i } else { best });
        Ok(proposals[best])
    }
}

/// The per-component mean of `actions` (not empty).
fn mean(actions: &[[f32; 2]]) -> [f32; 2] {
    let n = actions.len() as f32;
    let sum = actions.iter().fold([0.0f32; 2], |s, a| [s[0] + a[0], s[1] + a[1]]);
    [sum[0] / n, sum[1] / n]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rl::config::AgentConfig;

    const OBS: usize = 5;

    fn learners(seeds: &[u64]) -> Vec<Learner> {
        let cfg = AgentConfig { actor_hidden: [8, 8], critic_hidden: [8, 4], ..AgentConfig::default() };
        seeds.iter().map(|&s| Learner::new(OBS, 0, &cfg, s).unwrap()).collect()
    }

    #[test]
    fn one_member_acts_as_its_learner_and_mean_averages_the_members() {
        let ls = learners(&[1, 2, 3]);
        let obs = [0.3f32, -0.2, 0.9, 0.1, 0.5];
        let each: Vec<Vec<f32>> = ls.iter().map(|l| l.act(&obs, 1).unwrap()).collect();
        assert_eq!(Policy::single(&ls[1]).act(&obs).unwrap().to_vec(), each[1]);
        let m = Policy::ensemble(&ls, Combine::Mean).unwrap().act(&obs).unwrap();
        for k in 0..2 {
            let want = (each[0][k] + each[1][k] + each[2][k]) / 3.0;
            assert!((m[k] - want).abs() < 1e-6, "{k}: {} against {want}", m[k]);
        }
        // Seeds differ, so the mean is none of the members' actions.
        assert!(each.iter().all(|a| a.as_slice() != m.as_slice()));
    }

    #[test]
    fn critic_rule_picks_the_proposal_the_critics_value_most() {
        let ls = learners(&[4, 5, 6]);
        let obs = [0.1f32, 0.7, -0.4, 0.2, -0.9];
        let proposals: Vec<[f32; 2]> = ls
            .iter()
            .map(|l| {
                let a = l.act(&obs, 1).unwrap();
                [a[0], a[1]]
            })
            .collect();
        let scores: Vec<f64> = proposals
            .iter()
            .map(|p| ls.iter().map(|l| f64::from(l.as_ddpg().unwrap().value(&obs, p, 1).unwrap()[0])).sum())
            .collect();
        let best = (0..3).max_by(|&a, &b| scores[a].total_cmp(&scores[b])).unwrap();
        let got = Policy::ensemble(&ls, Combine::Critic).unwrap().act(&obs).unwrap();
        assert_eq!(got, proposals[best], "scores {scores:?}");
    }

    #[test]
    fn many_observations_act_as_each_alone() {
        let ls = learners(&[7, 8]);
        let obs = [0.1f32, 0.2, 0.3, 0.4, 0.5, -0.5, -0.4, -0.3, -0.2, -0.1];
        for combine in Combine::ALL {
            let p = Policy::ensemble(&ls, combine).unwrap();
            let many = p.act_many(&obs, 2).unwrap();
            let each: Vec<f32> = obs.chunks(OBS).flat_map(|o| p.act(o).unwrap()).collect();
            assert_eq!(many, each, "{combine}");
        }
    }

    #[test]
    fn rules_parse_by_name_and_an_unknown_one_names_the_choices() {
        assert_eq!("critic".parse::<Combine>(), Ok(Combine::Critic));
        assert_eq!("mean".parse::<Combine>(), Ok(Combine::Mean));
        let e = "vote".parse::<Combine>().unwrap_err();
        assert!(e.contains("mean, critic"), "{e}");
        assert!(Policy::ensemble(&[], Combine::Mean).is_err());
    }
}
