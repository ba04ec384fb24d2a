"""Assignments (a scenario plus its rules), their frozen versions, attempts, results and overrides.

An :class:`Assignment` holds the scenario fields of :mod:`simulator.scenario` as columns (the
table between the two is :mod:`assignments.scenario_columns`) and its requirements and ending
conditions as rows, so instructors edit them in the admin. Each time it is published or
launched, its scenario document is frozen into an :class:`AssignmentVersion` (one per distinct
document); an :class:`Attempt` points at the version it ran, so later edits never change how an
old attempt reads or grades. A student holds at most one open (launched or running) attempt,
and so does a station; a launched attempt that is not started within :data:`LAUNCH_EXPIRY`
expires. A :class:`Result` holds the final statistics and the grade; a
:class:`GradeOverride` row records every change an instructor makes to a grade — who, when,
why, and what it was before — and is never edited or deleted.
"""

from __future__ import annotations

from datetime import timedelta

from django.conf import settings
from django.core.exceptions import ValidationError
from django.db import models
from django.db.models import F, Q
from django.utils.translation import gettext_lazy as _

from assignments.wording import metric_choices
from simulator import rules
from simulator import scenario as scenario_schema

OPERATOR_CHOICES = [(op, op) for op in rules.OPS]


class Mix(models.TextChoices):
    WET = "wet", _("Wet mix")
    DRY = "dry", _("Dry mix")


class Assignment(models.Model):
    """One exercise: where and with what the student sprays, and how it is graded.

    organisation : the organisation that owns it; blank is the shared catalogue (the built-in
                   course), which only superusers edit
    goal         : what the student is asked to do, in plain words
    the scenario fields, in the units of :mod:`simulator.scenario`
    """

    title = models.CharField(max_length=200)
    organisation = models.ForeignKey("accounts.Organisation", on_delete=models.PROTECT, null=True,
                                     blank=True, related_name="assignments",
                                     help_text="Blank: the shared catalogue, for every organisation.")
    goal = models.TextField(help_text="What the student is asked to do, in plain words.")
    environment = models.CharField(max_length=64, default="drift",
                                   help_text="A built-in environment name or an environment's content hash.")
    robot = models.CharField(max_length=40, default="potenza")
    mix = models.CharField(max_length=3, choices=Mix.choices, default=Mix.WET)
    pump_m3h = models.FloatField("pump output (m³/h)", null=True, blank=True,
                                 help_text="Blank: the robot's default.")
    accelerator_pct = models.FloatField("accelerator dosage (% of cement)", null=True, blank=True)
    air_pressure_bar = models.FloatField("nozzle air pressure (bar)", null=True, blank=True)
    target_thickness_mm = models.FloatField("target thickness (mm)", default=50.0)
    assessed_region = models.CharField(
        max_length=200, blank=True,
        help_text="Region selector, e.g. left_wall, left_wall+crown, left_wall&chainage:2-6. Blank: everything.")
    time_limit_s = models.FloatField("time limit (s)", null=True, blank=True)
    step_hz = models.PositiveSmallIntegerField("simulation rate (steps/s)", default=60)
    targets = models.JSONField(default=list, blank=True,
                               help_text='Balloons to pop: [{"position": [x, y, z]}, ...] in metres.')
    good_distance_min_m = models.FloatField("good distance from (m)", default=scenario_schema.GOOD_DISTANCE_MIN_M)
    good_distance_max_m = models.FloatField("good distance to (m)", default=scenario_schema.GOOD_DISTANCE_MAX_M)
    good_angle_max_deg = models.FloatField("good angle up to (° off perpendicular)",
                                           default=scenario_schema.GOOD_ANGLE_MAX_DEG)
    published = models.BooleanField(default=False)
    builtin_key = models.CharField(max_length=80, unique=True, null=True, blank=True, editable=False)
    created_by = models.ForeignKey(settings.AUTH_USER_MODEL, on_delete=models.SET_NULL, null=True,
                                   blank=True, editable=False, related_name="+")
    created_at = models.DateTimeField(auto_now_add=True)
    updated_at = models.DateTimeField(auto_now=True)

    class Meta:
        ordering = ["title", "pk"]
        constraints = [
            models.CheckConstraint(condition=Q(mix__in=Mix.values), name="assignment_mix_known"),
            models.CheckConstraint(condition=Q(target_thickness_mm__gt=0), name="assignment_target_positive"),
            models.CheckConstraint(condition=Q(pump_m3h__isnull=True) | Q(pump_m3h__gt=0),
                                   name="assignment_pump_positive"),
            models.CheckConstraint(condition=Q(accelerator_pct__isnull=True) | Q(accelerator_pct__gte=0),
                                   name="assignment_accelerator_not_negative"),
            models.CheckConstraint(condition=Q(air_pressure_bar__isnull=True) | Q(air_pressure_bar__gt=0),
                                   name="assignment_air_positive"),
            models.CheckConstraint(condition=Q(time_limit_s__isnull=True) | Q(time_limit_s__gt=0),
                                   name="assignment_time_limit_positive"),
            models.CheckConstraint(condition=Q(step_hz__gte=10) & Q(step_hz__lte=1000),
                                   name="assignment_step_rate_range"),
            models.CheckConstraint(condition=Q(good_distance_min_m__gte=0)
                                   & Q(good_distance_max_m__gt=F("good_distance_min_m")),
                                   name="assignment_good_distance_band"),
            models.CheckConstraint(condition=Q(good_angle_max_deg__gt=0) & Q(good_angle_max_deg__lte=90),
                                   name="assignment_good_angle_range"),
        ]

    def __str__(self) -> str:
        return self.title


class RuleRow(models.Model):
    """What a requirement and an ending condition share: ``metric op value`` over a region."""

    position = models.PositiveSmallIntegerField(default=0)
    metric = models.CharField(max_length=64, choices=metric_choices)
    op = models.CharField("comparison", max_length=2, choices=OPERATOR_CHOICES, default=">=")
    value = models.FloatField(help_text="In the metric's unit: ratios 0–1, millimetres, m³, seconds.")
    region = models.CharField(max_length=40, blank=True,
                              help_text="Only for per-region metrics, e.g. crown. Blank: the assessed region.")

    class Meta:
        abstract = True
        ordering = ["position", "pk"]

    def __str__(self) -> str:
        region = f"@{self.region}" if self.region else ""
        return f"{self.metric}{region} {self.op} {self.value:g}"

    def clean(self) -> None:
        """Refuse a rule that cannot be built or can never hold, naming the field and why."""
        try:
            self.to_rule()
        except rules.RuleError as error:
            field = error.field if error.field in {f.name for f in self._meta.fields} else None
            raise ValidationError({field: error.message} if field else error.message) from None


class Requirement(RuleRow):
    """``metric op value`` the attempt must satisfy to pass; ``weight`` is its share of the score."""

    assignment = models.ForeignKey(Assignment, on_delete=models.CASCADE, related_name="requirements")
    weight = models.FloatField(default=1.0)

    class Meta(RuleRow.Meta):
        constraints = [
            models.CheckConstraint(condition=Q(op__in=list(rules.OPS)), name="requirement_op_known"),
            models.CheckConstraint(condition=Q(weight__gt=0), name="requirement_weight_positive"),
        ]

    def to_rule(self) -> rules.Requirement:
        """The pure rule; raises :class:`simulator.rules.RuleError` for an impossible one."""
        return rules.Requirement(self.metric, self.op, self.value, self.region or None, self.weight)


class EndingCondition(RuleRow):
    """``metric op value`` that ends the attempt when it holds (e.g. 2 m³ pumped)."""

    assignment = models.ForeignKey(Assignment, on_delete=models.CASCADE, related_name="ending_conditions")

    class Meta(RuleRow.Meta):
        constraints = [
            models.CheckConstraint(condition=Q(op__in=list(rules.OPS)), name="ending_condition_op_known"),
        ]

    def to_rule(self) -> rules.EndingCondition:
        return rules.EndingCondition(self.metric, self.op, self.value, self.region or None)


class AssignmentVersion(models.Model):
    """An assignment's scenario document, frozen; attempts point here."""

    assignment = models.ForeignKey(Assignment, on_delete=models.CASCADE, related_name="versions")
    number = models.PositiveIntegerField()
    scenario = models.JSONField(help_text="The validated scenario document (simulator.scenario).")
    digest = models.CharField(max_length=64, help_text="SHA-256 of the canonical scenario JSON.")
    created_at = models.DateTimeField(auto_now_add=True)

    class Meta:
        ordering = ["assignment", "-number"]
        constraints = [
            models.UniqueConstraint(fields=["assignment", "number"], name="version_number_unique"),
            models.UniqueConstraint(fields=["assignment", "digest"], name="version_document_unique"),
            models.CheckConstraint(condition=Q(number__gte=1), name="version_number_positive"),
        ]

    def __str__(self) -> str:
        return f"{self.assignment} v{self.number}"

    def to_scenario(self) -> scenario_schema.Scenario:
        return scenario_schema.validate_scenario(self.scenario)


class AttemptStatus(models.TextChoices):
    LAUNCHED = "launched", _("Launched")
    RUNNING = "running", _("Running")
    FINISHED = "finished", _("Finished, awaiting verification")
    VERIFIED = "verified", _("Verified")
    REJECTED = "rejected", _("Rejected")
    CANCELLED = "cancelled", _("Cancelled")
    EXPIRED = "expired", _("Expired (never started)")


# An open attempt holds its student and its station: neither may have a second one.
OPEN_STATUSES = (AttemptStatus.LAUNCHED, AttemptStatus.RUNNING)
# A finished attempt has its result from the station; only these can be graded again.
FINISHED_STATUSES = (AttemptStatus.FINISHED, AttemptStatus.VERIFIED, AttemptStatus.REJECTED)

# How long a launched attempt waits for its station to start it. Long enough to walk to the
# station, sign in there and load the scenario (fetching an environment takes a minute or two);
# short enough that a student who walked away does not keep the station from the next one.
LAUNCH_EXPIRY = timedelta(minutes=15)
# How long a running attempt's station may go unheard before the session counts as lost (its
# student and station are freed). Longer than any session and than most network outages: a
# station that comes back later with the result still has it stored (a late result wins).
SILENT_STATION_LIMIT = timedelta(hours=2)


class Attempt(models.Model):
    """One run of one assignment version by one student (launched → running → finished →
    verified or rejected; or, before it finished, cancelled by a person or expired unstarted)."""

    student = models.ForeignKey(settings.AUTH_USER_MODEL, on_delete=models.PROTECT, related_name="attempts")
    version = models.ForeignKey(AssignmentVersion, on_delete=models.PROTECT, related_name="attempts")
    station = models.ForeignKey("stations.Station", on_delete=models.SET_NULL, null=True, blank=True,
                                related_name="attempts")
    status = models.CharField(max_length=10, choices=AttemptStatus.choices, default=AttemptStatus.LAUNCHED)
    seed = models.PositiveIntegerField(default=0)
    note = models.TextField(blank=True, help_text="Why it was rejected, cancelled or expired.")
    launched_at = models.DateTimeField(auto_now_add=True)
    started_at = models.DateTimeField(null=True, blank=True)
    finished_at = models.DateTimeField(null=True, blank=True)
    closed_at = models.DateTimeField(null=True, blank=True, help_text="When it was cancelled or expired.")
    cancelled_by = models.ForeignKey(settings.AUTH_USER_MODEL, on_delete=models.PROTECT, null=True, blank=True,
                                     related_name="+")
    end_requested_at = models.DateTimeField(null=True, blank=True,
                                            help_text="When an instructor asked the station to end the session.")
    end_requested_by = models.ForeignKey(settings.AUTH_USER_MODEL, on_delete=models.PROTECT, null=True,
                                         blank=True, related_name="+")
    end_reason = models.CharField(max_length=300, blank=True, help_text="Why the instructor ended it.")

    class Meta:
        ordering = ["-launched_at", "-pk"]
        indexes = [models.Index(fields=["status", "launched_at"], name="attempt_status_launched")]
        constraints = [
            models.CheckConstraint(condition=Q(status__in=AttemptStatus.values), name="attempt_status_known"),
            models.CheckConstraint(condition=Q(finished_at__isnull=True) | Q(finished_at__gte=F("launched_at")),
                                   name="attempt_finishes_after_launch"),
            models.CheckConstraint(
                condition=Q(closed_at__isnull=True)
                | (Q(status__in=[AttemptStatus.CANCELLED, AttemptStatus.EXPIRED]) & Q(closed_at__gte=F("launched_at"))),
                name="attempt_closed_only_when_cancelled_or_expired"),
            models.CheckConstraint(condition=Q(cancelled_by__isnull=True) | Q(status=AttemptStatus.CANCELLED),
                                   name="attempt_cancelled_by_only_when_cancelled"),
            models.UniqueConstraint(fields=["student"], condition=Q(status__in=OPEN_STATUSES),
                                    name="attempt_one_open_per_student"),
            models.UniqueConstraint(fields=["station"], condition=Q(status__in=OPEN_STATUSES),
                                    name="attempt_one_open_per_station"),
        ]

    def __str__(self) -> str:
        return f"{self.version} by {self.student} ({self.get_status_display()})"

    @property
    def expires_at(self):
        """When a launched attempt expires if its station has not started it (None otherwise)."""
        if self.status != AttemptStatus.LAUNCHED or self.launched_at is None:
            return None
        return self.launched_at + LAUNCH_EXPIRY


class Result(models.Model):
    """The graded outcome of a finished attempt.

    stats        : the final statistics, flat, keyed by metric names (``metric@region`` per region)
    outcomes     : one entry per requirement (``Evaluation.to_dict()["requirements"]``)
    series       : statistics over time for the plots: ``{"time_s": [...], metric: [...]}``
    score/passed : the automatic grade; final_score/final_passed after any override
    """

    attempt = models.OneToOneField(Attempt, on_delete=models.PROTECT, related_name="result")
    stats = models.JSONField(default=dict)
    outcomes = models.JSONField(default=list)
    reason = models.TextField(blank=True, help_text="Why the attempt ended.")
    terminated = models.BooleanField(default=False)
    score = models.FloatField()
    passed = models.BooleanField()
    final_score = models.FloatField()
    final_passed = models.BooleanField()
    series = models.JSONField(default=dict, blank=True)
    thickness_map = models.FileField(upload_to="thickness-maps/%Y/%m/", blank=True)
    session_log = models.FileField(upload_to="session-logs/%Y/%m/", blank=True,
                                   help_text="The station's session log: what the replay verifies.")
    thickness_field = models.FileField(upload_to="thickness-fields/%Y/%m/", blank=True,
                                       help_text="The concrete thickness per vertex at the end (.npz).")
    upload_sha256 = models.CharField(max_length=64, blank=True,
                                     help_text="SHA-256 of the station's result document: a second upload "
                                               "of the same result is recognised and stored once.")
    station_version = models.CharField(max_length=40, blank=True)
    build = models.CharField(max_length=80, blank=True, help_text="The simulation build that ran the session.")
    report_a4 = models.FileField(upload_to="attempt-reports/%Y/%m/", blank=True)
    report_letter = models.FileField(upload_to="attempt-reports/%Y/%m/", blank=True)
    report_rendered_at = models.DateTimeField(null=True, blank=True,
                                              help_text="When the stored reports were rendered.")
    created_at = models.DateTimeField(auto_now_add=True)

    class Meta:
        ordering = ["-created_at", "-pk"]
        constraints = [
            models.CheckConstraint(condition=Q(score__gte=0) & Q(score__lte=100), name="result_score_range"),
            models.CheckConstraint(condition=Q(final_score__gte=0) & Q(final_score__lte=100),
                                   name="result_final_score_range"),
        ]

    def __str__(self) -> str:
        return f"{self.attempt}: {self.final_score:.0f} ({'passed' if self.final_passed else 'not passed'})"


class GradeOverride(models.Model):
    """An instructor's change to a grade, with the reason; append-only (the audit trail)."""

    result = models.ForeignKey(Result, on_delete=models.PROTECT, related_name="overrides")
    by = models.ForeignKey(settings.AUTH_USER_MODEL, on_delete=models.PROTECT, related_name="+")
    at = models.DateTimeField(auto_now_add=True)
    reason = models.TextField()
    passed = models.BooleanField()
    score = models.FloatField()
    previous_passed = models.BooleanField()
    previous_score = models.FloatField()

    class Meta:
        ordering = ["-at", "-pk"]
        constraints = [
            models.CheckConstraint(condition=~Q(reason=""), name="override_reason_required"),
            models.CheckConstraint(condition=Q(score__gte=0) & Q(score__lte=100), name="override_score_range"),
        ]

    def __str__(self) -> str:
        return f"{self.result.attempt}: set to {'passed' if self.passed else 'not passed'} by {self.by}"


class Verification(models.Model):
    """The server's replay of an attempt's session log, against the statistics its station
    reported: verified (the attempt counts) or not (it never counts).

    differences : the metrics the replay did not reproduce, ``[{"key", "station", "replay",
                  "message"}]`` (station/replay None where there is no number)
    nozzle_path : the replayed nozzle path seen from above for the report's plot,
                  ``{"x": [...], "y": [...], "spraying": [...]}`` in metres, thinned
    """

    result = models.OneToOneField(Result, on_delete=models.CASCADE, related_name="verification")
    verified = models.BooleanField()
    summary = models.TextField(help_text="What the replay found, in words.")
    differences = models.JSONField(default=list, blank=True)
    log_build = models.CharField(max_length=80, blank=True, help_text="The build that recorded the session log.")
    replay_build = models.CharField(max_length=80, help_text="The server's build that replayed it.")
    other_build = models.TextField(blank=True, help_text="Set when the two builds differ.")
    steps = models.PositiveIntegerField(default=0)
    session_s = models.FloatField("session time (s)", default=0.0)
    replay_s = models.FloatField("replay time (s)", default=0.0)
    stretches = models.PositiveSmallIntegerField(default=0, help_text="Stretches replayed side by side (0: from the start).")
    nozzle_path = models.JSONField(default=dict, blank=True)
    thickness_map = models.FileField(upload_to="verified-maps/%Y/%m/", blank=True,
                                     help_text="Rendered by the server from the stored thickness field.")
    created_at = models.DateTimeField(auto_now_add=True)

    class Meta:
        ordering = ["-created_at", "-pk"]

    def __str__(self) -> str:
        return f"{self.result.attempt}: {'verified' if self.verified else 'rejected'}"


class AttemptComment(models.Model):
    """An instructor's comment on an attempt (shown on its page and in its report)."""

    attempt = models.ForeignKey(Attempt, on_delete=models.CASCADE, related_name="comments")
    by = models.ForeignKey(settings.AUTH_USER_MODEL, on_delete=models.PROTECT, related_name="+")
    at = models.DateTimeField(auto_now_add=True)
    text = models.TextField(max_length=4000)

    class Meta:
        ordering = ["at", "pk"]
        constraints = [models.CheckConstraint(condition=~Q(text=""), name="attempt_comment_text_required")]

    def __str__(self) -> str:
        return f"{self.attempt}: comment by {self.by}"
