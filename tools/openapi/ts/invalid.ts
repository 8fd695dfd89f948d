// Mission bodies that are not missions: tsc --strict must reject every line marked INVALID (check.mjs counts
// the errors: one per marked line).
import type { paths } from "./fleetd-api";

type MissionSubmission = paths["/api/v1/missions"]["post"]["requestBody"]["content"]["application/json"];

export const noObject: MissionSubmission = { type: "delivery", target: "corridor2101" }; // INVALID: delivery needs object
export const wrongType: MissionSubmission = { type: "teleport", place: "corridor101" }; // INVALID: no such type
export const foreignField: MissionSubmission = { type: "goto", place: "corridor101", duration_s: 3 }; // INVALID: goto has no duration_s
export const badPriority: MissionSubmission = { type: "goto", place: "corridor101", priority: "high" }; // INVALID: priority is an integer
