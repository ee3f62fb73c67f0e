function mpc = tiny
%TINY  hand-written radial case for gridpoll's reader tests
%{
A block comment: its lines are not read. mpc.bus = [ not a table
%}
%% MATPOWER Case Format : Version 2
mpc.version = '2';

%%-----  Power Flow Data  -----%%
mpc.baseMVA = 50/5;  % an expression: 10

%% bus data
%	bus_i	type	Pd	Qd	Gs	Bs	area	Vm	Va	baseKV	zone	Vmax	Vmin
mpc.bus = [ %% (Pd and Qd in kW and kvar, converted below; Gs, Bs in MW, MVAr)
	42	1	100	60	0	0	1	1	0	12.66	1	1.1	0.9;
	7	3	0	0	0	0	1	1	0	12.66	1	1	1;
	10	2	90	-40	0	0	1	1	0	12.66	1	1.1	0.9;
	5	1	120	80	0	0.2	1	1	0	12.66	1	1.1	0.9;
	99	4	0	0	0	0	1	1	0	12.66	1	1.1	0.9;
	3	1	60	30 ...
		0.01	0	1	1	0	12.66	1	1.1	0.9;
];

%% generator data
mpc.gen = [
	7	0	0	10	-10	1.02	100	1	10	0;
	42	0.05	0	1	-1	1	100	0	1	0;
];

%% branch data
%	fbus	tbus	r	x	b	rateA	rateB	rateC	ratio	angle	status	angmin	angmax
mpc.branch = [  %% (r and x in ohms, converted to p.u. below)
	7	10	0.5	0.4	0.0001	0	0	0	0	0	1	-360	360;
	42	10	0.8	0.6	0	0	0	0	1	0	1	-360	360;
	10	5	1.0	0.9	0	0	0	0	0	0	1	-360	360;
	3	5	0.7	0.5	0	0	0	0	0	0	1	-360	360;
	42	3	2	2	0	0	0	0	0	0	0	-360	360;
];

mpc.gencost = [
	2	0	0	3	0	20	0;
	2	0	0	3	0	20	0;
];
mpc.bus_name = { 'a'; 'b' };

%% convert branch impedances from Ohms to p.u.
[PQ, PV, REF, NONE, BUS_I, BUS_TYPE, PD, QD, GS, BS, BUS_AREA, VM, ...
    VA, BASE_KV, ZONE, VMAX, VMIN, LAM_P, LAM_Q, MU_VMAX, MU_VMIN] = idx_bus;
[F_BUS, T_BUS, BR_R, BR_X, BR_B, RATE_A, RATE_B, RATE_C, ...
    TAP, SHIFT, BR_STATUS, PF, QF, PT, QT, MU_SF, MU_ST, ...
    ANGMIN, ANGMAX, MU_ANGMIN, MU_ANGMAX] = idx_brch;
Vbase = mpc.bus(2, BASE_KV) * 1e3;      %% the slack's row, in Volts
Sbase = mpc.baseMVA * 1e6;              %% in VA
mpc.branch(:, [BR_R BR_X]) = mpc.branch(:, [BR_R BR_X]) / (Vbase^2 / Sbase);
mpc.bus(:, [PD, QD]) = mpc.bus(:, [PD, QD]) / 1e3;
pf = 0.9;
mpc.bus(1, QD) = mpc.bus(1, PD) * sin(acos(pf));
mpc.bus(2:end, VMAX) = 1.05;
