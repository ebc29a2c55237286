(** * Procedures.v -- the four refinement procedures as witness instances

    Each procedure is modelled abstractly: the graph it builds from [G] is
    parameterised by the regions the Python code computes (convex hulls,
    half-spaces, ...).  Every lemma takes as hypotheses exactly the region
    subset obligations that z3 discharges in [verify.witness.verify_step],
    and concludes [witness_ok], hence (by [refine_sound]) [refines Gr G].

    New vertices are modelled with the vertex type [option V]: [Some v] is
    the old vertex [v], [None] the single fresh vertex of the step. *)

From Coq Require Import List.
Import ListNotations.
From AutoSpec Require Import Graph Refinement.

(** ** SeqRefine = ReachRefine + AvoidRefine on the edge [e = u -> u'] *)
Section Seq.
  Context {S V : Type} (Vdec : forall x y : V, {x = y} + {x <> y}).

  (** [B'] replaces [bv u'] (ReachRefine), [C] replaces [be u u']
      (AvoidRefine).  Same vertices, edges, source and final vertices. *)
  Definition seq_refine (G : graph S V) (u u' : V) (B' C : region S) : graph S V :=
    mkGraph (edge G)
      (fun x => if Vdec x u' then B' else bv G x)
      (fun x y => if Vdec x u then (if Vdec y u' then C else be G x y) else be G x y)
      (src G) (final G).

  Lemma seq_refine_witness : forall G u u' B' C,
      subset B' (bv G u') -> subset C (be G u u') ->
      witness_ok G (seq_refine G u u' B' C) Some.
  Proof.
    intros G u u' B' C HB HC.
    apply witness_total_ok; simpl.
    - congruence.
    - intros v a Ha; injection Ha as <-.
      destruct (Vdec v u') as [-> | _]; [exact HB | apply subset_refl].
    - intros a b a' b' He Ha Hb; injection Ha as <-; injection Hb as <-.
      split; [exact He |].
      destruct (Vdec a u) as [-> | _]; [destruct (Vdec b u') as [-> | _] |];
        auto using subset_refl.
    - reflexivity.
    - intros v Hv; exists v; auto.
  Qed.

  Theorem seq_refine_sound : forall G u u' B' C,
      subset B' (bv G u') -> subset C (be G u u') ->
      refines (seq_refine G u u' B' C) G.
  Proof. intros; eapply refine_sound, seq_refine_witness; eauto. Qed.

  (** The code's regions: [bv u' ∩ hull(reached)] and
      [be u u' \ hull(last k unsafe states)].  The obligations hold
      trivially (z3 still checks them, since the code may simplify). *)
  Corollary seq_refine_hulls_sound : forall G u u' (Hreach Havoid : region S),
      refines (seq_refine G u u' (inter (bv G u') Hreach) (diff (be G u u') Havoid)) G.
  Proof.
    intros; apply seq_refine_sound; [apply inter_subset_l | apply diff_subset].
  Qed.

  (** ReachRefine and AvoidRefine alone are SeqRefine with the other
      component left unchanged. *)
  Corollary reach_refine_sound : forall G u u' (Hreach : region S),
      refines (seq_refine G u u' (inter (bv G u') Hreach) (be G u u')) G.
  Proof. intros; apply seq_refine_sound; [apply inter_subset_l | apply subset_refl]. Qed.

  Corollary avoid_refine_sound : forall G u u' (Havoid : region S),
      refines (seq_refine G u u' (bv G u') (diff (be G u u') Havoid)) G.
  Proof. intros; apply seq_refine_sound; [apply subset_refl | apply diff_subset]. Qed.
End Seq.

(** ** Detours: a fresh unmapped vertex [w] between [u] and [u']

    [detour G u u' keep Bw C1 C2]: new vertex [None] with region [Bw], new
    edges [u -> w] (safe [C1]) and [w -> u'] (safe [C2]); the old edge
    [u -> u'] is kept iff [keep] holds.  AddRefine and the corrected
    OrRefine are both detours. *)
Section Detour.
  Context {S V : Type}.

  Definition detour (G : graph S V) (u u' : V) (keep : Prop) (Bw C1 C2 : region S)
    : graph S (option V) :=
    mkGraph
      (fun x y => match x, y with
                  | Some a, Some b => edge G a b /\ (keep \/ ~ (a = u /\ b = u'))
                  | Some a, None => a = u
                  | None, Some b => b = u'
                  | None, None => False
                  end)
      (fun x => match x with Some a => bv G a | None => Bw end)
      (fun x y => match x, y with
                  | Some a, Some b => be G a b
                  | Some _, None => C1
                  | None, _ => C2
                  end)
      (Some (src G))
      (fun x => match x with Some a => final G a | None => False end).

  (** Witness: the identity on old vertices, [w] unmapped.  The only
      macro-edge through [w] is [u -> w -> u'], which maps onto the edge
      [u -> u'] of [G]; hence the hypotheses.  [Bw] is unconstrained. *)
  Lemma detour_witness : forall G u u' keep Bw C1 C2,
      edge G u u' -> subset C1 (be G u u') -> subset C2 (be G u u') ->
      witness_ok G (detour G u u' keep Bw C1 C2) (fun x => x).
  Proof.
    intros G u u' keep Bw C1 C2 He H1 H2. constructor.
    - intros [v |] a Ha; [injection Ha as <- | discriminate]. apply subset_refl.
    - intros a l b a' b' Ha Hb Hp. subst a b.
      inversion Hp as [a0 b0 Hab | a0 c l0 b0 Hac Hc Hp']; subst.
      + (* a direct edge between old vertices *)
        destruct Hab as [Hab _]. split; [exact Hab |].
        intros x y [Hxy | []]. injection Hxy as <- <-. apply subset_refl.
      + (* through the fresh vertex: u -> w -> u' *)
        simpl in Hac. subst a'.
        inversion Hp' as [a1 b1 Hwb | a1 c1 l1 b1 Hwc Hc1 _]; subst.
        * simpl in Hwb. subst b'. split; [exact He |].
          intros x y [Hxy | [Hxy | []]]; injection Hxy as <- <-; assumption.
        * simpl in *; subst; simpl in *; contradiction.
    - reflexivity.
    - intros [v |] Hv; [exists v; auto | contradiction].
  Qed.

  Theorem detour_sound : forall G u u' keep Bw C1 C2,
      edge G u u' -> subset C1 (be G u u') -> subset C2 (be G u u') ->
      refines (detour G u u' keep Bw C1 C2) G.
  Proof. intros; eapply refine_sound, detour_witness; eauto. Qed.

  (** *** AddRefine: waypoint [w] with [bv w = be e ∩ hull(midpoints)],
      edges [u -> w -> u'] both with safe region [be e]; [e] removed. *)
  Definition add_refine (G : graph S V) (u u' : V) (Hmid : region S) : graph S (option V) :=
    detour G u u' False (inter (be G u u') Hmid) (be G u u') (be G u u').

  Theorem add_refine_sound : forall G u u' Hmid,
      edge G u u' -> refines (add_refine G u u' Hmid) G.
  Proof. intros; apply detour_sound; auto using subset_refl. Qed.

  (** *** OrRefine (corrected, copy vertex): for the weak edge [e = u -> u']
      and another parent [ui] of [u'], a fresh copy [c] of [ui] with
      [bv c = bv ui], edges [u -> c] (safe [be e]) and [c -> u'] (safe
      [be e ∩ be ui u']).  [keep] says whether [e] itself is kept; the
      theorem holds for both choices.  [edge G ui u'] is not even needed. *)
  Definition or_refine (G : graph S V) (u u' ui : V) (keep : Prop) : graph S (option V) :=
    detour G u u' keep (bv G ui) (be G u u') (inter (be G u u') (be G ui u')).

  Theorem or_refine_sound : forall G u u' ui keep,
      edge G u u' -> refines (or_refine G u u' ui keep) G.
  Proof.
    intros; apply detour_sound; auto using subset_refl, inter_subset_l.
  Qed.

  Corollary or_refine_removed_sound : forall G u u' ui,
      edge G u u' -> refines (or_refine G u u' ui False) G.
  Proof. intros; apply or_refine_sound; assumption. Qed.

  Corollary or_refine_kept_sound : forall G u u' ui,
      edge G u u' -> refines (or_refine G u u' ui True) G.
  Proof. intros; apply or_refine_sound; assumption. Qed.
End Detour.

(** ** PastRefine (corrected)

    [past_refine G u u' keep Bstar C sr Fstar]: new vertex [u* = None] with
    region [Bstar] (the code: [bv u ∩ {H >= 0}]), the same incoming edges as
    [u] with the same safe regions, and one outgoing edge [u* -> u'] with safe
    region [C] (the code: [be u u']).  [u] keeps all its other edges; it
    keeps [u -> u'] iff [keep] holds (the simplest choice, and the paper's
    "replace e", is [keep = False]).  [sr] is the source of the new graph:
    normally [Some (src G)]; if [u] is itself the source the code may make
    [u*] the source ([sr = None]).  [u*] is final iff [Fstar]. *)
Section Past.
  Context {S V : Type}.

  Definition past_refine (G : graph S V) (u u' : V) (keep : Prop)
      (Bstar C : region S) (sr : option V) (Fstar : Prop) : graph S (option V) :=
    mkGraph
      (fun x y => match x, y with
                  | Some a, Some b => edge G a b /\ (keep \/ ~ (a = u /\ b = u'))
                  | Some a, None => edge G a u
                  | None, Some b => b = u'
                  | None, None => False
                  end)
      (fun x => match x with Some a => bv G a | None => Bstar end)
      (fun x y => match x, y with
                  | Some a, Some b => be G a b
                  | Some a, None => be G a u
                  | None, _ => C
                  end)
      sr
      (fun x => match x with Some a => final G a | None => Fstar end).

  (** Witness: [u* |-> u], identity elsewhere (total). *)
  Definition past_h (u : V) (x : option V) : option V :=
    match x with Some a => Some a | None => Some u end.

  Lemma past_refine_witness : forall G u u' (keep : Prop) Bstar C sr (Fstar : Prop),
      edge G u u' ->
      subset Bstar (bv G u) ->          (* the obligation the paper misses *)
      subset C (be G u u') ->
      past_h u sr = Some (src G) ->
      (Fstar -> final G u) ->
      witness_ok G (past_refine G u u' keep Bstar C sr Fstar) (past_h u).
  Proof.
    intros G u u' keep Bstar C sr Fstar He HB HC Hsr HF.
    apply witness_total_ok.
    - intros [a |]; discriminate.
    - intros [v |] a Ha; injection Ha as <-; simpl; [apply subset_refl | exact HB].
    - intros [a |] [b |] a' b' Hab Ha Hb; simpl in *;
        injection Ha as <-; injection Hb as <-.
      + destruct Hab as [Hab _]; split; [exact Hab | apply subset_refl].
      + split; [exact Hab | apply subset_refl].
      + subst; split; [exact He | exact HC].
      + contradiction.
    - exact Hsr.
    - intros [v |] Hv; simpl in Hv; [exists v | exists u]; auto.
  Qed.

  Theorem past_refine_sound : forall G u u' (keep : Prop) Bstar C sr (Fstar : Prop),
      edge G u u' -> subset Bstar (bv G u) -> subset C (be G u u') ->
      past_h u sr = Some (src G) -> (Fstar -> final G u) ->
      refines (past_refine G u u' keep Bstar C sr Fstar) G.
  Proof. intros; eapply refine_sound, past_refine_witness; eauto. Qed.

  (** The code's choice: [bv u* = bv u ∩ H], [e] replaced, [u*] neither source
      nor final.  Sound for every half-space (indeed every region) [H]. *)
  Corollary past_refine_halfspace_sound : forall G u u' (H : region S),
      edge G u u' ->
      refines (past_refine G u u' False (inter (bv G u) H) (be G u u') (Some (src G)) False) G.
  Proof.
    intros; apply past_refine_sound; auto using inter_subset_l, subset_refl.
    contradiction.
  Qed.

  (** Variant: [u] is the source and [u*] becomes the new source. *)
  Corollary past_refine_source_sound : forall G u' (H : region S),
      edge G (src G) u' ->
      refines (past_refine G (src G) u' False (inter (bv G (src G)) H)
                 (be G (src G) u') None False) G.
  Proof.
    intros; apply past_refine_sound; auto using inter_subset_l, subset_refl.
    contradiction.
  Qed.
End Past.

(** ** RouteRefine: a chain of waypoints on one edge

    For an edge [e = u -> u'] that no run traversed, the Python side places
    waypoints [w1 ... wk] along a route found by exploration, with
    [bv wi = be e ∩ Bi] and every new edge safe in [be e]
    ([refine.procedures.route_refine]).  That graph is AddRefine applied
    [k] times, each time to the edge that still ends in [u']: the first
    application puts [w1] between [u] and [u'], the next puts [w2] between
    [w1] and [u'], and so on; the safe set of [wi -> u'] is [be e]
    throughout.  Each application is sound, and soundness composes. *)
Section Route.
  Context {S : Type}.

  Fixpoint route_refine {V : Type} (G : graph S V) (u u' : V) (boxes : list (region S))
    : pgraph S :=
    match boxes with
    | [] => PG G
    | B :: rest => route_refine (add_refine G u u' B) None (Some u') rest
    end.

  Theorem route_refine_sound : forall boxes (V : Type) (G : graph S V) u u',
      edge G u u' -> refines (pG (route_refine G u u' boxes)) G.
  Proof.
    induction boxes as [| B rest IH]; intros V G u u' He.
    - intros z T Hs; exact Hs.
    - simpl. eapply refines_trans.
      + apply IH. reflexivity.
      + apply add_refine_sound; exact He.
  Qed.

End Route.
