"""A small data.transportation.gov-layout CSV (25 columns) made from the real NGSIM subset (raw
layout, 18 columns): the recipe test's input. Each period is a different slice of the subset's
vehicles with ids renumbered from 1, as in the real export (ids restart in every period):
  us-101 period 1: the original times; us-101 period 2: 15 minutes later (contiguous with the
  first, as the real US-101 periods are); i-80: another day's origin. Plus a few rows of a site
  the recipe must leave out (lankershim)."""
HEADER = ("Vehicle_ID,Frame_ID,Total_Frames,Global_Time,Local_X,Local_Y,Global_X,Global_Y,v_length,v_Width,"
          "v_Class,v_Vel,v_Acc,Lane_ID,O_Zone,D_Zone,Int_ID,Section_ID,Direction,Movement,Preceding,Following,"
          "Space_Headway,Time_Headway,Location")
PERIODS = (("us-101", 0), ("us-101", 900_000), ("i-80", -5_400_000_000))   # location, Global_Time shift (ms)


def read_vehicles(subset_path):
    tracks = {}
    with open(subset_path) as f:
        for line in f:
            fields = line.split()
            if len(fields) == 18:
                tracks.setdefault(int(fields[0]), []).append(fields)
    return [tracks[v] for v in sorted(tracks)]


def export_row(fields, vehicle, shift, location):
    out = list(fields)
    out[0] = str(vehicle)
    out[3] = str(int(fields[3]) + shift)
    return ",".join(out[:14] + [""] * 6 + out[14:] + [location])


def make_export_csv(subset_path, out_path, vehicles_per_period=12):
    """-> the number of vehicles written per period."""
    vehicles = read_vehicles(subset_path)
    with open(out_path, "w") as f:
        f.write(HEADER + "\n")
        for p, (location, shift) in enumerate(PERIODS):
            part = vehicles[p * vehicles_per_period:(p + 1) * vehicles_per_period]
            for j, track in enumerate(part):
                for fields in track:
                    f.write(export_row(fields, j + 1, shift, location) + "\n")
        for fields in vehicles[-1][:5]:
            f.write(export_row(fields, 1, 0, "lankershim") + "\n")
    return vehicles_per_period
