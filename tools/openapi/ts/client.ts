// A small typed client of fleetd, on the types openapi-typescript generates from GET /openapi.json
// (check.mjs writes them to ./fleetd-api.d.ts beside a copy of this file). tsc --strict must accept it.
import type { components, paths } from "./fleetd-api";

type MissionSubmission = paths["/api/v1/missions"]["post"]["requestBody"]["content"]["application/json"];
type Created = paths["/api/v1/missions"]["post"]["responses"]["201"]["content"]["application/json"];
type Plan = paths["/api/v1/plans/current"]["get"]["responses"]["200"]["content"]["application/json"];
type ApiError = components["schemas"]["Error"];

export async function submit(base: string, body: MissionSubmission): Promise<Created> {
  const r = await fetch(base + "/api/v1/missions", {
    method: "POST",
    headers: { "Content-Type": "application/json" },
    body: JSON.stringify(body),
  });
  if (r.status !== 201) throw new Error(((await r.json()) as ApiError).error.message);
  return (await r.json()) as Created;
}

export async function currentPlan(base: string): Promise<Plan> {
  const r = await fetch(base + "/api/v1/plans/current");
  return (await r.json()) as Plan;
}

export async function main(base: string): Promise<string[]> {
  const delivery: MissionSubmission = { type: "delivery", object: "water", target: "corridor2101", priority: 1 };
  const batch: MissionSubmission = {
    missions: [
      { type: "goto", place: "corridor101", robot: "robot1" },
      { type: "patrol", places: ["corridor101", "corridor202"], rounds: 2 },
      { type: "surveillance", place: "corridor303", duration_s: 2.5 },
    ],
  };
  const created = await submit(base, delivery);
  await submit(base, batch);
  const first = created.missions[0];
  const robot: string | null = first.assigned_robot;
  const plan = await currentPlan(base);
  const lines: string[] = [`${first.id} ${first.status} ${robot ?? "-"}`, `plan ${plan.id} ${plan.status} ${plan.execution}`];
  for (const r of plan.robots) {
    for (const a of r.actions) lines.push(`${r.robot} ${a.id ?? "-"} ${a.action} ${a.args.to ?? a.args.place ?? ""} ${a.state}`);
  }
  return lines;
}
